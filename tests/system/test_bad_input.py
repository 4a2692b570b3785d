"""The bad-input matrix: every command, every kind of bad value. Each must give one line on
stderr that names the value and what is allowed, exit code 2, no traceback, no MLflow run
left RUNNING, and no file written (writes are atomic: nothing half-written either)."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from designrl.select.reference import reference_path
from tests.system.servers import clean_env

# The default space's reference network, given explicitly in another space.
DEFAULT_REFERENCE = reference_path("symmetric")

# (name, arguments, text the one line must contain). Files named here are made by `_files`.
CASES = [
    ("unknown module", ["simulate", "design=lxl"], "'x'"),
    ("wrong design length", ["simulate", "design=ll"], "design 'll'"),
    ("invalid design", ["simulate", "design=nln"], "design 'nln' is invalid"),
    ("unknown preset", ["rank", "terrain=bumpy"], "unknown terrain preset 'bumpy' (allowed:"),
    ("missing file", ["rank", "terrain.file=missing.npy"], "missing.npy: no such file"),
    ("unknown format", ["rank", "terrain.file=map.dem"], "unknown format '.dem'"),
    ("not a geotiff", ["rank", "terrain.file=map.tif"], "not a readable GeoTIFF"),
    ("geographic dem", ["rank", "terrain.file=degrees.tif"], "a geographic CRS (pixel size in"),
    ("dem in feet", ["rank", "terrain.file=feet.tif"], "horizontal unit Foot (EPSG 9002)"),
    ("three-band tif", ["rank", "terrain.file=rgb.tif"], "an elevation model has one band"),
    ("dem all no-data", ["rank", "terrain.file=nodata.tif"], "100 % of the cells have no"),
    ("few points", ["rank", "terrain.file=few.ply"], "10 points; at least terrain.cloud."),
    ("nan point", ["rank", "terrain.file=nan.ply"], "1 points with non-finite coordinates"),
    (
        "kilometre cloud",
        ["rank", "terrain.file=wide.pcd", "terrain.file_cell_size=0.01"],
        "over the limit of 16,777,216 (use larger cells",
    ),
    ("not a cloud", ["rank", "terrain.file=fake.las"], "not a readable LAS/LAZ point cloud"),
    ("ply without z", ["rank", "terrain.file=flat.ply"], "the PLY cloud has no z field"),
    (
        "sparse cloud",
        ["rank", "terrain.file=sparse.ply", "terrain.cloud.align=none"],
        "% of the cells have no height (allowed: terrain.file_max_holes=0.5)",
    ),
    ("no ground plane", ["rank", "terrain.file=sparse.ply"], "too few points to fit a ground"),
    ("route without map", ["select", "route=route.yaml"], "route='route.yaml': needs terrain.file"),
    (
        "route format",
        ["select", "terrain.file=few.ply", "route=route.txt"],
        "unknown format '.txt'",
    ),
    (
        "route off the map",
        ["rank", "terrain.file=site.npy", "terrain.file_cell_size=0.05", "route=far.yaml"],
        "segment 1 from (2.0, 40.0) m: 100 % of its 16 x 4 m window is beyond the",
    ),
    (
        "route and verify",
        ["select", "terrain.file=site.npy", "route=far.yaml", "verify=2"],
        "verify=2: not available with a route",
    ),
    (
        "bad crop",
        ["rank", "terrain.file=few.ply", "terrain.cloud.crop=[1,0,0,1]"],
        "terrain.cloud.crop=[1.0, 0.0, 0.0, 1.0]: expected [x0, x1, y0, y1] with x0 < x1",
    ),
    ("empty npy", ["rank", "terrain.file=empty.npy"], "empty.npy"),
    ("empty text", ["rank", "terrain.file=empty.csv"], "empty.csv"),
    ("non-finite npy", ["rank", "terrain.file=nan.npy"], "non-finite heights"),
    ("non-finite text", ["rank", "terrain.file=inf.csv"], "non-finite heights"),
    ("wrong shape", ["rank", "terrain.file=cube.npy"], "is not a 2-D grid"),
    ("too tall", ["rank", "terrain.file=tall.npy"], "allowed |h| <= 5.0 m"),
    ("huge npy", ["rank", "terrain.file=huge.npy"], "over the limit of 16777216"),
    ("pickled npy", ["rank", "terrain.file=objects.npy"], "not a plain numeric .npy"),
    ("npz named npy", ["rank", "terrain.file=archive.npy"], "an .npz archive"),
    ("zero-byte npy", ["rank", "terrain.file=nothing.npy"], "not a plain numeric .npy"),
    ("not a png", ["rank", "terrain.file=fake.png"], "not a readable PNG"),
    ("text garbage", ["rank", "terrain.file=words.csv"], "not a numeric grid"),
    ("trials zero", ["simulate", "trials=0"], "trials=0: must be between 1 and 1000"),
    ("trials huge", ["rank", "trials=100000"], "trials=100000: must be between 1 and 1000"),
    ("output format", ["simulate", "output=xml"], "output='xml': allowed: table, json"),
    ("unknown key", ["train", "dqn.lrr=1"], "Key 'lrr' not in 'DQNConfig'"),
    ("wrong type", ["train", "train.episodes=many"], "'many' of type 'str' could not be"),
    ("episodes zero", ["train", "train.episodes=0"], "train.episodes=0: must be at least 1"),
    (
        "mirror asymmetric",
        ["train", "design_space=asymmetric", "train.mirror=true"],
        "train.mirror=true: design space 'asymmetric' is not mirror-invariant",
    ),
    (
        "thompson one head",
        ["train", "dqn.exploration=thompson", "dqn.heads=1"],
        "needs dqn.heads >= 2",
    ),
    ("heads zero", ["train", "dqn.heads=0"], "dqn.heads=0: must be"),
    ("actors zero", ["train", "ray.num_actors=0"], "ray.num_actors=0: must be at least 1"),
    ("failure policy", ["train", "sim.on_failure=ignore"], "allowed: score, retry"),
    ("logger", ["train", "logger.name=wandb"], "logger.name='wandb': allowed: mlflow, none"),
    ("unknown experiment", ["train", "experiment=huge"], "unknown experiment preset 'huge'"),
    ("resume missing", ["train", "resume=gone.pt"], "resume='gone.pt': no such checkpoint"),
    ("sweep value", ["train", "-m", "dqn.lr=1e-3,fast"], "'fast' of type 'str'"),
    ("sweep metric", ["train", "-m", "sweep.metric=loss"], "sweep.metric='loss': allowed:"),
    ("missing checkpoint", ["select", "checkpoint=nothere.pt"], "nothere.pt"),
    ("truncated checkpoint", ["select", "checkpoint=truncated.pt"], "truncated.pt"),
    ("pickled checkpoint", ["select", "checkpoint=pickled.pt"], "pickled.pt"),
    (
        "other design space",
        ["select", "design_space=asymmetric"],
        "design_space=asymmetric: no checkpoint given and no reference network ships",
    ),
    (
        "other design space checkpoint",
        ["select", "design_space=asymmetric", f"checkpoint={DEFAULT_REFERENCE}"],
        "trained for design space 'symmetric' (slots",
    ),
    ("k zero", ["select", "k=0"], "k=0: must be at least 1"),
    ("k too big", ["select", "k=13"], "k=13: must be between 1 and 12"),
    ("samples zero", ["select", "samples=0"], "samples=0: must be between 1 and 100000"),
    ("verify negative", ["select", "verify=-1"], "verify=-1: must be"),
    ("verify too many", ["select", "verify=13"], "verify=13: must be between 0 and 12"),
    ("verify not a number", ["select", "verify=three"], "'three' of type 'str'"),
    ("select mode", ["select", "mode=greedy"], "mode='greedy': allowed: sample, exhaustive"),
    ("evaluate checkpoint", ["evaluate", "checkpoint=nothere.pt"], "nothere.pt"),
    (
        "cache not sqlite",
        ["evaluate", "evaluation.cache_path=/etc/passwd"],
        "evaluation.cache_path=/etc/passwd: cannot open the simulation cache",
    ),
    (
        "cache in a file",
        ["evaluate", "evaluation.cache_path=/etc/passwd/cache.sqlite"],
        "cannot open the simulation cache",
    ),
    ("truth trials zero", ["evaluate", "evaluation.truth_trials=0"], "evaluation.truth_trials=0"),
    ("explore gui", ["explore", "gui=qt"], "gui='qt': allowed: browser, pybullet"),
    ("explore height", ["explore", "explore.height=0.5"], "explore.height=0.5: must lie in"),
    ("explore range", ["explore", "explore.height_range=[0.2,0.1]"], "explore.height_range="),
    ("explore port", ["explore", "explore.port=70000"], "explore.port=70000: must be between"),
    ("explore speed", ["explore", "explore.speed=0"], "explore.speed=0.0: must be between"),
    ("explore frame", ["explore", "explore.frame_size=[5]"], "explore.frame_size=[5]"),
    ("explore checkpoint", ["explore", "checkpoint=truncated.pt"], "truncated.pt"),
    ("explore pickled", ["explore", "checkpoint=pickled.pt"], "pickled.pt"),
    (
        "explore design space",
        ["explore", "design_space=asymmetric"],
        "design_space=asymmetric: no checkpoint given and no reference network ships",
    ),
    (
        "explore design space checkpoint",
        ["explore", "design_space=asymmetric", f"checkpoint={DEFAULT_REFERENCE}"],
        "trained for design space 'symmetric' (slots",
    ),
    # Hostile checkpoint and terrain files: refused from os.stat or their first bytes, in
    # one line, whatever their name; a FIFO or a device read would hang or never end.
    ("ckpt passwd", ["select", "checkpoint=/etc/passwd"], "/etc/passwd: not a designrl check"),
    ("ckpt directory", ["select", "checkpoint=ckpts"], "ckpts: is a directory, not a checkpoint"),
    ("ckpt device", ["select", "checkpoint=/dev/zero"], "/dev/zero: is a character device"),
    ("ckpt fifo", ["select", "checkpoint=pipe.pt"], "pipe.pt: is a FIFO (named pipe), not a"),
    ("ckpt device link", ["select", "checkpoint=zero.pt"], "is a symlink to /dev/zero, a char"),
    ("ckpt zip lookalike", ["select", "checkpoint=lookalike.pt"], "lookalike.pt: not a designrl"),
    ("resume text", ["train", "resume=notes.txt", "logger=none"], "notes.txt: not a designrl"),
    ("evaluate passwd", ["evaluate", "checkpoint=/etc/passwd"], "/etc/passwd: not a designrl"),
    ("explore passwd", ["explore", "checkpoint=/etc/passwd"], "/etc/passwd: not a designrl"),
    ("terrain directory", ["rank", "terrain.file=x.npy"], "x.npy: is a directory, not a height"),
    ("terrain device link", ["rank", "terrain.file=z.csv"], "z.csv: is a symlink to /dev/zero"),
    ("terrain fifo", ["rank", "terrain.file=f.csv"], "f.csv: is a FIFO (named pipe), not a"),
    # Values the schema bounds, refused while the config is composed.
    ("batch zero", ["train", "dqn.batch_size=0"], "dqn.batch_size=0: must be between 1 and"),
    ("lr negative", ["train", "dqn.lr=-1"], "dqn.lr=-1.0: must be between 0 (excluded) and 1"),
    ("seed negative", ["simulate", "design=lwl", "seed=-3"], "seed=-3: must be between 0 and"),
    (
        "terrain seed negative",
        ["simulate", "design=lwl", "terrain.seed=-1"],
        "terrain.seed=-1: must be between 0 and",
    ),
    ("unknown bench", ["bench", "speed"], "unknown benchmark 'speed' (allowed:"),
    ("curve variant", ["bench", "curve", "curve.run=[fast]"], "no variant 'fast' (variants:"),
    ("soak minutes", ["bench", "soak", "soak.minutes=0"], "soak.minutes=0.0: must be"),
    (
        "surrogate simulations",
        ["bench", "surrogate", "surrogate.simulations=12"],
        "surrogate.simulations=12: needs at least two courses of 12 valid designs",
    ),
    (
        "surrogate seeds",
        ["bench", "surrogate", "surrogate.seeds=[1,1]"],
        "surrogate.seeds=[1, 1]: give one or more distinct seeds",
    ),
    (
        "real relief",
        ["bench", "real", "evaluation.real_reliefs=[0.15,0]"],
        "evaluation.real_reliefs=[0.15, 0.0]: ",
    ),
    ("real patches", ["bench", "real", "evaluation.real_patches=9"], "evaluation.real_patches=9"),
    ("landform share", ["train", "train.terrain.landform.share=2"], "train.terrain.landform.sha"),
    ("landform kind", ["simulate", "terrain.landform.kinds=[dunes]"], "'dunes'"),
    (
        "landform relief",
        ["simulate", "terrain.landform.relief=[0.5,0.1]"],
        "terrain.landform.relief=[0.5, 0.1]",
    ),
    (
        "landform without kinds",
        ["simulate", "design=www", "terrain.landform.share=1", "terrain.landform.kinds=[]"],
        "terrain.landform.kinds=[]: give at least one kind",
    ),
    ("unknown command", ["fly"], "unknown command 'fly' (allowed:"),
    ("not an override", ["simulate", "lwl"], "argument 'lwl' is not a key=value override"),
]


def _files(folder: Path) -> None:
    """The bad files the cases name."""
    np.save(folder / "empty.npy", np.zeros((0,), dtype=np.float32))
    (folder / "empty.csv").write_text("")
    grid = np.zeros((40, 100), dtype=np.float32)
    grid[3, 4] = np.nan
    np.save(folder / "nan.npy", grid)
    (folder / "inf.csv").write_text("0,0,0\n0,inf,0\n0,0,0\n")
    np.save(folder / "cube.npy", np.zeros((4, 4, 4), dtype=np.float32))
    np.save(folder / "tall.npy", np.full((10, 10), 50.0, dtype=np.float32))
    # 4097 x 4097 one-byte cells: over the limit, refused by its header before it is read.
    huge = np.lib.format.open_memmap(folder / "huge.npy", "w+", np.uint8, (4097, 4097))
    del huge
    np.save(folder / "objects.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with (folder / "archive.npy").open("wb") as archive:
        np.savez(archive, heights=np.zeros((10, 10)))
    (folder / "nothing.npy").write_bytes(b"")
    (folder / "fake.png").write_bytes(b"this is not a PNG")
    (folder / "map.dem").write_bytes(b"elevation")
    (folder / "route.txt").write_text("waypoints: [[0, 0], [10, 0]]\n")
    (folder / "far.yaml").write_text("waypoints: [[2, 40], [20, 40]]\n")
    np.save(folder / "site.npy", np.zeros((100, 400), dtype=np.float32))
    (folder / "map.tif").write_bytes(b"II*\x00")
    _clouds_and_models(folder)
    (folder / "words.csv").write_text("low,high\nmid,flat\n")
    (folder / "truncated.pt").write_bytes(b"PK\x03\x04 truncated zip")
    import pickle

    class Boom:
        def __reduce__(self):  # type: ignore[no-untyped-def]
            return (exec, ("open('PWNED', 'w').write('x')",))

    (folder / "pickled.pt").write_bytes(pickle.dumps({"payload": Boom()}))
    (folder / "ckpts").mkdir()
    os.mkfifo(folder / "pipe.pt")
    (folder / "zero.pt").symlink_to("/dev/zero")
    with zipfile.ZipFile(folder / "lookalike.pt", "w") as lookalike:  # torch's layout only
        lookalike.writestr("archive/data.pkl", b"\x80\x02}q\x00(X\x01garbage")
        lookalike.writestr("archive/version", "3\n")
    (folder / "notes.txt").write_text("notes from a run, not a checkpoint\n")
    (folder / "x.npy").mkdir()
    (folder / "z.csv").symlink_to("/dev/zero")
    os.mkfifo(folder / "f.csv")


def _clouds_and_models(folder: Path) -> None:
    """Bad point clouds and elevation models, written by the libraries that read them."""
    from tests.scans import write_geotiff, write_pcd, write_ply

    rng = np.random.default_rng(0)
    write_ply(rng.random((10, 3)), folder / "few.ply")
    cloud = rng.random((500, 3))
    cloud[7, 2] = np.nan
    write_ply(cloud, folder / "nan.ply")
    write_pcd(rng.random((500, 3)) * [2000.0, 1000.0, 1.0], folder / "wide.pcd")
    (folder / "fake.las").write_bytes(b"LASF but nothing after")
    from plyfile import PlyData, PlyElement

    flat = np.zeros(200, dtype=[("x", "f4"), ("y", "f4")])
    PlyData([PlyElement.describe(flat, "vertex")]).write(str(folder / "flat.ply"))
    write_ply(rng.random((400, 3)) * [16.0, 4.0, 0.05] - [1.0, 2.0, 0.0], folder / "sparse.ply")
    grid = np.zeros((80, 320))
    write_geotiff(grid, folder / "degrees.tif", pixel=1e-5, model=2)
    write_geotiff(grid, folder / "feet.tif", units=9002)
    write_geotiff(np.full((80, 320), -9999.0), folder / "nodata.tif", nodata=-9999)
    import tifffile

    tifffile.imwrite(folder / "rgb.tif", np.zeros((80, 320, 3), dtype=np.uint8))


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bad")
    _files(path)
    return path


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize(("name", "args", "expected"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(
    folder: Path, name: str, args: list[str], expected: str
) -> None:
    before = _listing(folder)
    result = subprocess.run(
        [sys.executable, "-m", "designrl", *args],
        cwd=folder,
        capture_output=True,
        text=True,
        env=clean_env(),
        timeout=300,
    )
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("designrl: error: "), result.stderr
    assert expected in lines[0], lines[0]
    assert "Traceback" not in result.stderr + result.stdout
    written = _listing(folder) - before
    # Not even an MLflow store: a run id is looked up only in a store that exists.
    assert written == set(), written
    assert not (folder / "PWNED").exists()
    if (folder / "mlflow.db").exists():
        from mlflow.tracking import MlflowClient

        client = MlflowClient(tracking_uri=f"sqlite:///{folder / 'mlflow.db'}")
        ids = [e.experiment_id for e in client.search_experiments()]
        running = [r.info.run_id for r in client.search_runs(ids) if r.info.status == "RUNNING"]
        assert not running


def test_the_matrix_covers_every_command_and_at_least_25_inputs() -> None:
    assert len(CASES) >= 25
    assert {c[1][0] for c in CASES} >= {
        "simulate",
        "rank",
        "train",
        "select",
        "evaluate",
        "explore",
        "bench",
    }
