"""The command line, run as a user runs it: a subprocess of the installed console script."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DESIGNRL = [sys.executable, "-m", "designrl"]


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run(
        DESIGNRL + args, cwd=cwd, capture_output=True, text=True, env=env, timeout=600
    )


def test_simulate_prints_one_json_object_and_leaves_no_output_folders(tmp_path: Path) -> None:
    result = run(
        [
            "simulate",
            "design=lwl",
            "terrain=low",
            "terrain.seed=3",
            "output=json",
            "trials=2",
            "sim.control_steps=30",
        ],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    record = json.loads(result.stdout)
    assert set(record) == {"design", "terrain", "trials", "mean", "min", "max", "failed"}
    assert record["design"] == "lwl"
    assert record["terrain"]["preset"] == "low" and record["terrain"]["seed"] == 3
    assert len(record["trials"]) == 2 and record["failed"] == [False, False]
    assert record["min"] <= record["mean"] <= record["max"]
    assert list(tmp_path.iterdir()) == []


def test_simulate_table_output(tmp_path: Path) -> None:
    result = run(
        ["simulate", "design=www", "terrain=flat", "trials=1", "sim.control_steps=30"], tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert "design www on flat terrain (seed 0)" in result.stdout
    assert "trial 1:" in result.stdout and "mean" in result.stdout


def test_rank_json_is_sorted_best_first_and_covers_every_valid_design(tmp_path: Path) -> None:
    result = run(
        [
            "rank",
            "terrain=high",
            "terrain.seed=3",
            "output=json",
            "trials=1",
            "sim.control_steps=24",
        ],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    record = json.loads(result.stdout)
    assert set(record) == {"terrain", "designs"}
    designs = record["designs"]
    assert sorted(d["design"] for d in designs) == sorted(
        "lll llw lwl lww wll wlw wwl www lnl lnw wnl wnw".split()
    )
    means = [d["mean"] for d in designs]
    assert means == sorted(means, reverse=True)
    assert set(designs[0]) == {"design", "mean", "min", "max", "failed"}
    assert list(tmp_path.iterdir()) == []


def test_rank_takes_a_terrain_file(tmp_path: Path) -> None:
    grid = np.zeros((40, 200))
    grid[:, 60:70] = 0.05
    np.save(tmp_path / "course.npy", grid)
    result = run(
        [
            "rank",
            f"terrain.file={tmp_path / 'course.npy'}",
            "terrain.file_cell_size=0.1",
            "trials=1",
            "sim.control_steps=12",
        ],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "ranking on file" in result.stdout and "max" not in result.stderr.lower()
    assert "tallest block 0.050 m" in result.stdout


def _bad_files(tmp_path: Path) -> dict[str, Path]:
    np.save(tmp_path / "nan.npy", np.full((10, 10), np.nan))
    np.save(tmp_path / "line.npy", np.zeros(10))
    (tmp_path / "text.txt").write_text("1 2\nx y\n")
    (tmp_path / "folder.npy").mkdir()
    return {
        "nan": tmp_path / "nan.npy",
        "line": tmp_path / "line.npy",
        "text": tmp_path / "text.txt",
        "folder": tmp_path / "folder.npy",
    }


BAD_INPUTS = [
    (["simulate", "design=lxl"], "unknown module 'x'"),
    (["simulate", "design=lwlw"], "has 4 modules"),
    (["simulate", "design=nln"], "'nln' is invalid"),
    (["simulate", "terrain=bumpy"], "unknown terrain preset 'bumpy' (allowed: flat, high, low"),
    (["rank", "terrain=bumpy"], "unknown terrain preset 'bumpy'"),
    (["simulate", "terrain.file=/no/such/file.npy"], "no such file"),
    (["simulate", "terrain.file={nan}"], "non-finite"),
    (["simulate", "terrain.file={folder}"], "is a directory"),
    (["simulate", "terrain.file={line}"], "is not a 2-D grid"),
    (["rank", "terrain.file={text}"], "not a numeric grid"),
    (["simulate", "terrain.wobble=1"], "Key 'wobble' not in 'TerrainConfig'"),
    (["simulate", "terrain.seed=abc"], "Value 'abc'"),
    (["simulate", "output=xml"], "output='xml': allowed: table, json"),
    (["simulate", "trials=0"], "trials=0: must be between 1 and 1000"),
    (["simulate", "sim.collision=mesh"], "sim.collision='mesh'"),
    (["simulate", "design"], "not a key=value override"),
    (["fly"], "unknown command 'fly'"),
    (["bench", "warp"], "unknown benchmark 'warp'"),
]


@pytest.mark.parametrize(("args", "fragment"), BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_bad_input_gives_one_line_and_exit_code_2(
    tmp_path: Path, args: list[str], fragment: str
) -> None:
    files = _bad_files(tmp_path)
    args = [a.format(**files) for a in args]
    result = run(args, tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0]
    assert "Traceback" not in result.stderr
    assert result.stdout == ""


def test_rank_writes_a_plot_of_the_ranking_and_the_height_map(tmp_path: Path) -> None:
    from PIL import Image

    target = tmp_path / "plots" / "ranking.png"
    result = run(
        ["rank", "terrain=mid", "trials=1", "sim.control_steps=12", f"plot={target}"], tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert f"plot written to {target}" in result.stdout
    with Image.open(target) as image:
        assert image.format == "PNG" and image.width > 500 and image.height > 400
    assert [p.name for p in target.parent.iterdir()] == ["ranking.png"]


def test_an_unwritable_plot_path_is_refused_before_printing(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    result = run(
        ["rank", "trials=1", "sim.control_steps=6", f"plot={tmp_path / 'file' / 'x.png'}"], tmp_path
    )
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "cannot write there" in result.stderr


TRAIN_BAD_INPUTS = [
    (["train", "dqn.lr=fast"], "Value 'fast'"),
    (["train", "replay.size=3"], "Key 'size' not in 'ReplayConfig'"),
    (["train", "experiment=huge"], "unknown experiment preset 'huge'"),
    (["train", "logger.name=wandb"], "logger.name='wandb': allowed: mlflow, none"),
    (["train", "train.episodes=0"], "train.episodes=0: must be at least 1"),
    (["train", "ray.num_actors=0"], "ray.num_actors=0"),
    (["train", "resume=/no/such/checkpoint.pt"], "no such checkpoint file"),
    (["train", "logger.tracking_uri=http://127.0.0.1:9"], "unreachable"),
]


@pytest.mark.parametrize(
    ("args", "fragment"), TRAIN_BAD_INPUTS, ids=[" ".join(a) for a, _ in TRAIN_BAD_INPUTS]
)
def test_bad_train_input_fails_before_any_simulation(
    tmp_path: Path, args: list[str], fragment: str
) -> None:
    result = run([*args, "experiment=quick"] if "experiment=" not in args[1] else args, tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr[-2000:])
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    assert fragment in lines[0]
    assert not (tmp_path / "checkpoints").exists()


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real (barely trained) checkpoint from two in-process episodes."""
    from designrl.config.loading import load_config
    from designrl.rl.builder import make_trainer
    from designrl.rl.episodes import LocalPool
    from designrl.sim.factory import make_design_space

    folder = tmp_path_factory.mktemp("ckpt")
    config = load_config(
        [
            "experiment=quick",
            "logger=none",
            "train.episodes=2",
            "train.learning_starts=2",
            "sim.control_steps=4",
            "train.eval_terrains=0",
        ]
    )
    trainer = make_trainer(
        config, make_design_space(config), LocalPool(config), folder / "checkpoint.pt"
    )
    trainer.run()
    return folder / "checkpoint.pt"


def test_select_prints_the_ranked_designs(tmp_path: Path, tiny_checkpoint: Path) -> None:
    result = run(["select", f"checkpoint={tiny_checkpoint}", "terrain=low", "k=3"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert "sample mode" in result.stdout and "estimate m" in result.stdout
    rows = [line for line in result.stdout.splitlines() if "/100" in line]
    assert len(rows) == 3 and "samples were invalid designs" in result.stdout


def test_calibrate_refits_the_uncertainty_model_in_place(
    tmp_path: Path, tiny_checkpoint: Path
) -> None:
    import torch

    from designrl.rl.checkpoint import load_checkpoint

    checkpoint = tmp_path / "run.pt"
    checkpoint.write_bytes(tiny_checkpoint.read_bytes())
    before = load_checkpoint(checkpoint)
    assert "uncertainty" not in before  # trained without calibration
    # The run's own settings (experiment=quick: 1 trial); seed=5 is not the run's seed 0,
    # and the courses are drawn from the run's.
    args = [f"checkpoint={checkpoint}", "experiment=quick", "sim.control_steps=10"]
    result = run(["calibrate", *args, "ray.num_actors=1", "seed=5"], tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "on 2 courses of seed 0" in result.stdout and "written to" in result.stdout
    after = load_checkpoint(checkpoint)
    model = after["uncertainty"]
    assert (model["courses"], model["designs"]) == (2, 24)  # every valid design, each course
    # The default course-height bands: a floor for each, those without a course of their
    # own (two courses fill at most two) taking a neighbour's.
    assert model["band_edges"] == [0.03, 0.06, 0.1] and len(model["band_floors"]) == 4
    assert all(f > 0 for f in model["band_floors"]) and model["step_scale"] == 0
    # The default fit: each band's floor the smallest that covers 68.3 % of its samples.
    assert model["fit"] == "coverage" and model["within_1std"] >= 0.6827
    # The samples it was fitted on lie beside the checkpoint, and refit to the same model.
    from designrl.rl.uncertainty import CalibrationSample, fit_samples

    kept = json.loads((tmp_path / "run.calibration.json").read_text())
    assert kept["model"] == model and len(kept["samples"]) == 24
    samples = [
        CalibrationSample(**{**c, "distances": tuple(c["distances"])}) for c in kept["samples"]
    ]
    assert {len(c.distances) for c in samples} == {1}
    assert len({c.course_seed for c in samples}) == 2
    assert fit_samples(samples, 2, model["band_edges"], model["fit"]).to_json() == model
    weights = before["learner"]["online"]
    assert all(torch.equal(weights[k], after["learner"]["online"][k]) for k in weights)
    # select reads the refit model: every design gets a standard deviation.
    shown = run(["select", f"checkpoint={checkpoint}", "terrain=low", "output=json"], tmp_path)
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert all(row["std"] > 0 for row in json.loads(shown.stdout)["designs"])
    # Bad input: one line, exit 2, the checkpoint untouched.
    written = checkpoint.read_bytes()
    for bad, fragment in [
        (["train.calibration_terrains=0"], "train.calibration_terrains=0: calibrate needs"),
        (["train.terrain.observation.shape=[40,20]"], "observation grid over x"),
        (["trials=3"], "trained with 1 trials per design, this config has trials=3"),
        (["train.terrain.start_clearance=0.9"], "trained on train.terrain.start_clearance=0.6"),
    ]:
        refused = run(["calibrate", *args, *bad], tmp_path)
        assert refused.returncode == 2, refused.stderr[-2000:]
        assert len(refused.stderr.strip().splitlines()) == 1 and fragment in refused.stderr
    assert checkpoint.read_bytes() == written
    missing = run(["calibrate"], tmp_path)
    assert missing.returncode == 2 and "checkpoint=None" in missing.stderr


SELECT_BAD_INPUTS = [
    (["checkpoint=/no/such/file.pt"], "no such checkpoint file"),
    (["checkpoint={corrupt}"], "unreadable or truncated"),
    (["checkpoint={evil}"], "refused"),
    (["checkpoint={ckpt}", "design_space=asymmetric"], "trained for design space 'symmetric'"),
    (
        ["checkpoint={ckpt}", "design_space=wheel_leg_asymmetric"],
        "trained for design space 'symmetric' (slots ['front', 'middle', 'back'], modules "
        "['l', 'w', 'n']), not 'wheel_leg_asymmetric'",
    ),
    (
        ["checkpoint={ckpt}", "design_space.module_kinds.w=leg"],
        "trained for design space 'symmetric'",
    ),
    (["checkpoint={ckpt}", "terrain.observation.shape=[40,20]"], "observation grid"),
    (["checkpoint={ckpt}", "k=0"], "k=0: must be at least 1"),
    (["checkpoint={ckpt}", "k=13"], "k=13"),
    (["checkpoint={ckpt}", "samples=0"], "samples=0"),
    (["checkpoint={ckpt}", "mode=greedy"], "mode='greedy': allowed: sample, exhaustive"),
    (["checkpoint={ckpt}", "terrain.file={nan}"], "non-finite"),
    (["checkpoint=models:/no_such_model/1"], "checkpoint='models:/no_such_model/1'"),
]


@pytest.mark.parametrize(
    ("args", "fragment"), SELECT_BAD_INPUTS, ids=[" ".join(a) for a, _ in SELECT_BAD_INPUTS]
)
def test_bad_select_input_gives_one_line_and_exit_code_2(
    tmp_path: Path, tiny_checkpoint: Path, args: list[str], fragment: str
) -> None:
    import torch

    class Payload:
        def __reduce__(self):  # type: ignore[no-untyped-def]
            return (print, ("pwned",))

    torch.save({"format": "designrl/checkpoint/1", "x": Payload()}, tmp_path / "evil.pt")
    (tmp_path / "corrupt.pt").write_bytes(tiny_checkpoint.read_bytes()[:300])
    np.save(tmp_path / "nan.npy", np.full((10, 10), np.nan))
    files = {
        "ckpt": tiny_checkpoint,
        "corrupt": tmp_path / "corrupt.pt",
        "evil": tmp_path / "evil.pt",
        "nan": tmp_path / "nan.npy",
    }
    result = run(["select", *[a.format(**files) for a in args]], tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr[-2000:])
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    assert fragment in lines[0]
    assert "pwned" not in result.stdout


def test_simulate_records_a_gif_of_the_rollout(tmp_path: Path) -> None:
    from PIL import Image

    target = tmp_path / "rollout.gif"
    result = run(
        [
            "simulate",
            "design=lwl",
            "terrain=low",
            "trials=1",
            "sim.control_steps=12",
            "render=gif",
            f"render_file={target}",
        ],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    with Image.open(target) as image:
        assert image.n_frames == 6 and image.size == (320, 240)
        first = np.asarray(image.convert("RGB"))
        image.seek(5)
        last = np.asarray(image.convert("RGB"))
    assert first.std() > 10  # a scene, not a blank frame
    assert np.abs(first.astype(int) - last.astype(int)).mean() > 1  # the view moves
    bad = run(["simulate", "render=avi"], tmp_path)
    assert bad.returncode == 2 and "render='avi': allowed: gif, mp4" in bad.stderr


def test_select_takes_a_scan_and_answers_as_for_the_map_it_was_made_from(tmp_path: Path) -> None:
    """A tilted, noisy PLY scan of a known course and the course's own grid get the same
    best design from the reference network (up to a tie), and estimates within 5 % of the
    best (the scan's few millimetres of error move the max-pooled observation a little)."""
    from designrl.config.loading import load_config
    from designrl.sim.terrain import generate_height_map
    from tests.scans import scan_of, write_ply

    known = generate_height_map(load_config(["terrain=high", "terrain.seed=5"]).terrain)
    np.save(tmp_path / "course.npy", np.flipud(known.heights.T))  # rows = y, top row largest
    write_ply(scan_of(known, seed=2), tmp_path / "scan.ply")
    answers = {}
    for name in ("course.npy", "scan.ply"):
        result = run(
            [
                "select",
                f"terrain.file={name}",
                "terrain.file_cell_size=0.05",
                "mode=exhaustive",
                "k=12",
                "output=json",
            ],
            tmp_path,
        )
        assert result.returncode == 0, result.stderr
        answers[name] = {d["design"]: d["estimate"] for d in json.loads(result.stdout)["designs"]}
        if name == "scan.ply":
            assert "points gridded to 320 x 80 cells at 0.05 m, levelled by 4.0 deg" in (
                result.stderr
            )
    grid, scan = answers["course.npy"], answers["scan.ply"]
    # The same best design, or one the grid itself rates within 1 % of its best: the
    # reference network rates wll and lll on this course 6.408 and 6.402 m, a tie that the
    # scan's error may break either way.
    best_of_scan = max(scan, key=scan.__getitem__)
    assert grid[best_of_scan] >= 0.99 * max(grid.values()), (grid, scan)
    # Every estimate within 5 % of the course's best distance: the scan shifts them all by
    # about 0.15 m here, a small part of each estimate's own std (0.7-2.2 m).
    assert max(abs(grid[d] - scan[d]) for d in grid) < 0.05 * max(grid.values()), (grid, scan)


def _site(folder: Path) -> None:
    """A 42 x 12 m elevation model at 312 m above sea level: low, mid and high block
    courses side by side along x on a gentle slope, and a route across it."""
    from designrl.config.loading import load_config
    from designrl.sim.terrain import generate_height_map
    from tests.scans import write_geotiff

    parts = [
        generate_height_map(
            load_config(
                [f"terrain={c}", "terrain.seed=1", "terrain.length=14", "terrain.width=12"]
            ).terrain
        ).heights
        for c in ("low", "mid", "high")
    ]
    heights = np.concatenate(parts, axis=0) + 312.0
    heights += 0.01 * np.arange(heights.shape[0])[:, None] * 0.05  # a 1 % slope east
    write_geotiff(np.flipud(heights.T), folder / "site.tif", pixel=0.05)
    (folder / "route.yaml").write_text("waypoints: [[1.5, 6], [20, 6], [38, 8]]\n")


def test_select_along_a_route_across_an_elevation_model(tmp_path: Path) -> None:
    _site(tmp_path)
    result = run(
        ["select", "terrain.file=site.tif", "route=route.yaml", "output=json", "plot=route.png"],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    answer = json.loads(result.stdout)
    route = answer["route"]
    assert route["rule"] == "min" and route["length_m"] == pytest.approx(36.61, abs=0.01)
    assert [s["index"] for s in route["segments"]] == [1, 2, 3]
    assert all(s["length_m"] == pytest.approx(15.0) for s in route["segments"])
    # The whole route's ranking is by each design's worst segment, of the segments' answers.
    for entry in route["designs"]:
        assert entry["worst"] == pytest.approx(min(entry["segments"]), abs=1e-4)
        for segment, value in zip(route["segments"], entry["segments"], strict=True):
            listed = {d["design"]: d["estimate"] for d in segment["designs"]}
            if entry["design"] in listed:
                assert listed[entry["design"]] == pytest.approx(value, abs=1e-4)
    worst = [e["worst"] for e in route["designs"]]
    assert worst == sorted(worst, reverse=True)
    assert "3 segments across the 42.0 x 12.0 m map" in result.stderr
    assert (tmp_path / "route.png").stat().st_size > 20_000


def test_rank_simulates_every_design_on_every_segment_of_a_route(tmp_path: Path) -> None:
    _site(tmp_path)
    (tmp_path / "short.yaml").write_text("start: [1.5, 6]\nheading_deg: 0\nlength: 20\n")
    result = run(
        [
            "rank",
            "terrain.file=site.tif",
            "route=short.yaml",
            "trials=1",
            "sim.control_steps=20",
            "output=json",
            "k=12",
        ],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    route = json.loads(result.stdout)["route"]
    assert len(route["segments"]) == 2 and len(route["designs"]) == 12
    for segment in route["segments"]:
        assert {"design", "mean"} <= set(segment["designs"][0])


@pytest.mark.parametrize("command", ["select", "rank", "simulate", "train", "evaluate"])
def test_a_bad_config_is_refused_before_torch_ray_or_pybullet_load(
    command: str, tmp_path: Path
) -> None:
    # In-process main() in a fresh interpreter, so sys.modules shows what the refusal loaded.
    probe = (
        "import sys; from designrl.apps.cli import main; "
        f"code = main([{command!r}, 'terrain=bumpy']); "
        "print(code, sorted(m for m in ('torch', 'ray', 'pybullet') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.stdout.split("\n")[0] == "2 []", result.stdout + result.stderr
    assert result.stderr == (
        "designrl: error: unknown terrain preset 'bumpy' (allowed: flat, high, low, mid, "
        "mixed, random)\n"
    )
    assert list(tmp_path.iterdir()) == []
