"""Hostile files, in process: every checkpoint and terrain file that is not what it should
be is refused in one line (``UsageError``) before anything heavy is read, whatever its name;
a checkpoint write that fails leaves the old checkpoint and no temporary file; a lock keeps
a second writer out."""

from __future__ import annotations

import copy
import errno
import json
import os
import signal
import subprocess
import sys
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from designrl.config.loading import load_config
from designrl.config.schema import LoggerConfig, TerrainConfig
from designrl.errors import ServiceError, UsageError
from designrl.rl import checkpoint as checkpoint_module
from designrl.rl.builder import make_trainer
from designrl.rl.checkpoint import (
    FORMAT,
    MAX_CHECKPOINT_BYTES,
    check_training_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from designrl.rl.episodes import EpisodeRequest, EpisodeResult, LocalPool
from designrl.rl.trainer import Trainer
from designrl.runtime.files import atomic_write, exclusive_lock
from designrl.select.reference import reference_checkpoint
from designrl.select.selector import load_selector, selector_from_checkpoint
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import MAX_FILE_BYTES, load_height_map

TINY = [
    "experiment=quick",
    "logger=none",
    "train.episodes=2",
    "train.learning_starts=2",
    "sim.control_steps=4",
    "sim.settle_steps=1",
    "train.eval_terrains=0",
]


def _refused(load: Callable[[], object], *fragments: str) -> str:
    """The one-line message ``load`` is refused with; it must hold every fragment."""
    with pytest.raises(UsageError) as raised:
        load()
    message = str(raised.value)
    assert "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


@pytest.fixture()
def never_blocks() -> Iterator[None]:
    """A read of a FIFO would block for ever: fail the test after 20 s instead."""

    def expired(signum: int, frame: object) -> None:
        raise TimeoutError("blocked on a file that should have been refused")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.fixture()
def opened(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every path opened with ``os.open`` (how ``designrl.runtime.files`` opens files)."""
    paths: list[str] = []
    real_open = os.open

    def spy(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
        paths.append(str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", spy)  # designrl.runtime.files calls os.open
    return paths


def _special_files(folder: Path) -> dict[str, Path]:
    """A directory, a FIFO and symlinks to devices, a FIFO, a folder and nothing."""
    (folder / "folder.pt").mkdir()
    os.mkfifo(folder / "pipe.pt")
    links = {
        "zero.pt": "/dev/zero",
        "urandom.ckpt": "/dev/urandom",
        "pipe-link": str(folder / "pipe.pt"),
        "folder-link.pt": str(folder / "folder.pt"),
        "dangling.pt": str(folder / "gone"),
    }
    for name, target in links.items():
        (folder / name).symlink_to(target)
    return {name: folder / name for name in ["folder.pt", "pipe.pt", *links]}


# -- checkpoints: the file ----------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "fragments"),
    [
        ("folder.pt", ["is a directory, not a checkpoint file"]),
        ("pipe.pt", ["is a FIFO (named pipe), not a checkpoint file"]),
        ("zero.pt", ["is a symlink to /dev/zero, a character device, not a checkpoint file"]),
        ("urandom.ckpt", ["is a symlink to /dev/urandom, a character device"]),
        ("pipe-link", ["is a symlink to", "pipe.pt, a FIFO (named pipe)"]),
        ("folder-link.pt", ["is a symlink to", "folder.pt, a directory"]),
        ("dangling.pt", ["no such file (a symlink to a missing file)"]),
    ],
)
def test_a_checkpoint_that_is_not_a_regular_file_is_refused_unopened(
    tmp_path: Path, never_blocks: None, opened: list[str], name: str, fragments: list[str]
) -> None:
    path = _special_files(tmp_path)[name]
    _refused(lambda: load_checkpoint(path), f"checkpoint {path}: ", *fragments)
    assert opened == []


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_devices_are_never_opened(opened: list[str], device: str) -> None:
    _refused(lambda: load_checkpoint(Path(device)), "a character device, not a checkpoint")
    assert opened == []


def _zip_like_torch(path: Path) -> Path:
    """A zip archive laid out like torch's, whose pickle is garbage."""
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("archive/data.pkl", b"\x80\x02}q\x00(X\x01garbage")
        archive.writestr("archive/version", "3\n")
        archive.writestr("archive/byteorder", "little")
    return path


def _not_checkpoints(folder: Path) -> dict[str, Path]:
    good = folder / "good.pt"
    save_checkpoint({"a": torch.arange(1000)}, good)
    made = {
        "text.pt": b"hello, I am a checkpoint\n",
        "random.bin": np.random.default_rng(0).bytes(4096),
        "empty.pt": b"",
        "truncated.pt": good.read_bytes()[:400],
        "legacy-pickle.pt": b"\x80\x02]q\x00(K\x01K\x02e.",
    }
    for name, data in made.items():
        (folder / name).write_bytes(data)
    paths = {name: folder / name for name in made}
    paths["passwd"] = Path("/etc/passwd")
    paths["zip.pt"] = _zip_like_torch(folder / "zip.pt")
    with zipfile.ZipFile(folder / "plain.zip", "w") as archive:
        archive.writestr("readme.txt", "not torch")
    paths["plain.zip"] = folder / "plain.zip"
    torch.save([1, 2, 3], folder / "list.pt")
    paths["list.pt"] = folder / "list.pt"
    return paths


@pytest.mark.parametrize(
    ("name", "fragment"),
    [
        ("text.pt", "not a designrl checkpoint (not a torch zip archive"),
        ("random.bin", "not a designrl checkpoint (not a torch zip archive"),
        ("empty.pt", "not a designrl checkpoint (not a torch zip archive"),
        ("legacy-pickle.pt", "not a designrl checkpoint (not a torch zip archive"),
        ("passwd", "not a designrl checkpoint (not a torch zip archive"),
        ("truncated.pt", "not a designrl checkpoint: unreadable or truncated (RuntimeError: "),
        ("zip.pt", "not a designrl checkpoint"),
        ("plain.zip", "not a designrl checkpoint: unreadable or truncated"),
        ("list.pt", "format 'list', expected 'designrl/checkpoint/1'"),
    ],
)
def test_a_file_that_is_not_a_checkpoint_is_refused_by_name(
    tmp_path: Path, name: str, fragment: str
) -> None:
    path = _not_checkpoints(tmp_path)[name]
    _refused(lambda: load_checkpoint(path), f"checkpoint {path}: {fragment}")


def test_garbage_after_a_zip_header_is_always_one_line(tmp_path: Path) -> None:
    """Torch's readers raise many exception types on damaged archives: every one is caught."""
    good = tmp_path / "good.pt"
    save_checkpoint(
        {"a": torch.randn(64, 8), "b": [1, 2.5, "x"], "c": {"d": torch.arange(9)}}, good
    )
    data = good.read_bytes()
    rng = np.random.default_rng(1)
    damaged = tmp_path / "damaged.pt"
    for _ in range(300):
        copy_ = bytearray(data)
        start = int(rng.integers(4, len(copy_)))
        copy_[start : start + int(rng.integers(1, 32))] = rng.bytes(int(rng.integers(1, 32)))
        damaged.write_bytes(bytes(copy_[: int(rng.integers(start, len(copy_) + 1))]))
        try:
            load_checkpoint(damaged)
        except UsageError as error:
            assert "\n" not in str(error)


def test_a_checkpoint_over_the_size_limit_is_refused_from_its_size(
    tmp_path: Path, opened: list[str]
) -> None:
    huge = tmp_path / "huge.pt"
    with huge.open("wb") as handle:  # sparse: nothing is written but the size
        handle.truncate(MAX_CHECKPOINT_BYTES + 1)
    _refused(lambda: load_checkpoint(huge), "is over the 4 GiB limit for a checkpoint file")
    small = tmp_path / "small.pt"
    save_checkpoint({"a": torch.zeros(1000)}, small)
    _refused(lambda: load_checkpoint(small, max_bytes=1000), "over the 1000 bytes limit")
    assert str(huge) not in opened and str(small) not in opened


# -- checkpoints: what they hold ----------------------------------------------------------
class IdlePool:
    """A pool that takes episodes and never runs them: enough to load a checkpoint."""

    num_workers = 1
    restarts = 0
    resubmitted = 0

    def __init__(self) -> None:
        self.submitted: list[EpisodeRequest] = []

    def submit(self, request: EpisodeRequest) -> None:
        self.submitted.append(request)

    def wait(self, timeout: float) -> list[EpisodeResult]:
        return []

    def workers(self) -> list[str]:
        return ["idle"]

    def close(self) -> None:
        pass


def _fresh_trainer(path: Path) -> Trainer:
    config = load_config(TINY)
    return make_trainer(config, make_design_space(config), IdlePool(), path)


@pytest.fixture(scope="module")
def training_state(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A real (barely trained) checkpoint's payload: two episodes, one optimizer step."""
    config = load_config(TINY)
    path = tmp_path_factory.mktemp("trained") / "checkpoint.pt"
    trainer = make_trainer(config, make_design_space(config), LocalPool(config), path)
    trainer.run()
    state = load_checkpoint(path)
    assert state["learner"]["optimizer"]["state"], "the optimizer took a step"
    return state


def _set(tree: dict[str, Any], key: str, value: Any) -> None:
    """``tree[a][b] = value`` for ``key`` ``"a/b"`` (weight names hold dots)."""
    *parents, last = key.split("/")
    for part in parents:
        tree = tree[part]
    tree[last] = value


def _delete(tree: dict[str, Any], key: str) -> None:
    *parents, last = key.split("/")
    for part in parents:
        tree = tree[part]
    del tree[last]


def _nan(tensor: torch.Tensor) -> torch.Tensor:
    broken = tensor.clone()
    broken.view(-1)[0] = float("nan")
    return broken


MUTATIONS: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    ("no replay", lambda s: _delete(s, "replay"), "'replay' is missing"),
    ("no counters", lambda s: _delete(s, "counters"), "'counters' is missing"),
    (
        "counter as text",
        lambda s: _set(s, "counters/completed", "2"),
        "'counters.completed' is str, expected integer",
    ),
    (
        "weights reshaped",
        lambda s: _set(s, "learner/online/head.0.weight", torch.zeros(3, 3)),
        "'learner.online.head.0.weight' has shape [3, 3], expected",
    ),
    (
        "weights as float64",
        lambda s: _set(
            s, "learner/target/head.0.bias", s["learner"]["target"]["head.0.bias"].double()
        ),
        "'learner.target.head.0.bias' has dtype torch.float64, expected torch.float32",
    ),
    (
        "NaN weights",
        lambda s: _set(
            s, "learner/online/head.0.weight", _nan(s["learner"]["online"]["head.0.weight"])
        ),
        "'learner.online.head.0.weight' holds non-finite values (NaN or inf)",
    ),
    (
        "a weight too many",
        lambda s: _set(s, "learner/online/extra", torch.zeros(1)),
        "'learner.online' has weights ['extra'] this network does not",
    ),
    (
        "a weight missing",
        lambda s: _delete(s, "learner/online/head.0.bias"),
        "'learner.online' lacks the weights ['head.0.bias']",
    ),
    (
        "replay rows disagree",
        lambda s: _set(s, "replay/count", 5),
        "rows, replay.count is 5",
    ),
    (
        "replay over capacity",
        lambda s: _set(s, "replay/count", 10**9),
        "'replay.count' is 1000000000; this replay holds 0 to 1000",
    ),
    (
        "actions out of range",
        lambda s: _set(s, "replay/action", s["replay"]["action"] + 7),
        "'replay.action' holds actions outside 0..2",
    ),
    (
        "terrain index out of range",
        lambda s: _set(s, "replay/terrain_index", s["replay"]["terrain_index"] + 99),
        "'replay.terrain_index' points outside the 2 stored terrains",
    ),
    (
        "replay state columns",
        lambda s: _set(s, "replay/state", torch.zeros(6, 5)),
        "'replay.state' has shape [6, 5], expected [any, 12]",
    ),
    (
        "optimizer state reshaped",
        lambda s: _set(
            s,
            "learner/optimizer/state",
            {
                0: {
                    "step": torch.tensor(1.0),
                    "exp_avg": torch.zeros(2),
                    "exp_avg_sq": torch.zeros(2),
                }
            },
        ),
        "'learner.optimizer.state[0].exp_avg' has shape [2], expected",
    ),
    (
        "optimizer groups",
        lambda s: _set(s, "learner/optimizer/param_groups", []),
        "'learner.optimizer.param_groups' has 0 groups, expected 1",
    ),
    (
        "torch rng",
        lambda s: _set(s, "torch_rng", torch.zeros(4, dtype=torch.uint8)),
        "'torch_rng' has shape [4], expected",
    ),
    ("numpy rng", lambda s: _delete(s, "rng"), "'rng' is missing"),
    (
        "numpy rng of another generator",
        lambda s: _set(s, "rng/bit_generator", "MT19937"),
        "not a checkpoint this run can resume (ValueError: ",
    ),
    (
        "completed ids",
        lambda s: _set(s, "completed_ids", torch.zeros(7, dtype=torch.int64)),
        "'completed_ids' has 7 ids, not counters.completed",
    ),
    (
        "pending actions",
        lambda s: _set(s, "pending", [{"episode_id": 1, "actions": [0, 9, 0]}]),
        "'pending[0].actions' holds actions outside 0..2",
    ),
    (
        "pending not a mapping",
        lambda s: _set(s, "pending", ["episode"]),
        "'pending[0].episode_id' is missing",
    ),
    (
        "unlogged metrics",
        lambda s: _set(s, "unlogged_metrics", [["train/x", "high", 0, 0]]),
        "'unlogged_metrics[0]' is not [key, value, timestamp, step]",
    ),
    ("run id", lambda s: _set(s, "run_id", 7), "'run_id' is int, expected text"),
    (
        "other design space",
        lambda s: _set(s, "design_space/modules", ["l", "w"]),
        "does not match this config's 'symmetric'",
    ),
    (
        "other observation grid",
        lambda s: _set(s, "observation/shape", [40, 20]),
        "trained on the observation grid",
    ),
]


@pytest.mark.parametrize(("name", "mutate", "fragment"), MUTATIONS, ids=[m[0] for m in MUTATIONS])
def test_resume_refuses_a_checkpoint_of_the_wrong_structure(
    tmp_path: Path,
    training_state: dict[str, Any],
    name: str,
    mutate: Callable[[dict[str, Any]], None],
    fragment: str,
) -> None:
    state = copy.deepcopy(training_state)
    del state["format"]
    mutate(state)
    path = tmp_path / "mutated.pt"
    save_checkpoint(state, path)
    trainer = _fresh_trainer(tmp_path / "new" / "checkpoint.pt")
    _refused(lambda: trainer.load(path), f"checkpoint {path}: ", fragment)


def test_resume_takes_the_unchanged_checkpoint(
    tmp_path: Path, training_state: dict[str, Any]
) -> None:
    state = copy.deepcopy(training_state)
    state["pending"] = [{"episode_id": 1, "actions": [0, 1, 0]}]
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(state, path)
    trainer = _fresh_trainer(tmp_path / "checkpoint.pt")
    trainer.load(path)
    assert trainer.completed == 2 and trainer.saved_episodes == 2
    assert [r.episode_id for r in trainer.pool.submitted] == [1]  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("run_id", "fragment"),
    [("../../elsewhere", "is '../../elsewhere', not an MLflow run id"), (7, "is int, expected")],
)
def test_a_training_checkpoint_run_id_is_a_run_id_not_a_path(
    training_state: dict[str, Any], run_id: object, fragment: str
) -> None:
    """The run id names the resume lock file: a path in it is refused."""
    state = {**training_state, "run_id": run_id}
    _refused(lambda: check_training_checkpoint(state, "checkpoint c.pt"), "'run_id' ", fragment)
    check_training_checkpoint({**training_state, "run_id": "0123abcd" * 4}, "checkpoint c.pt")


@pytest.fixture(scope="module")
def network_only() -> dict[str, Any]:
    state = load_checkpoint(reference_checkpoint())
    del state["format"]
    return state


def _config(change: Callable[[dict[str, Any]], None]) -> Callable[[dict[str, Any]], None]:
    def mutate(state: dict[str, Any]) -> None:
        config = json.loads(state["config"])
        change(config)
        state["config"] = json.dumps(config)

    return mutate


SELECTOR_MUTATIONS: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    ("no config", lambda s: _delete(s, "config"), "'config' is missing"),
    ("config not JSON", lambda s: _set(s, "config", "{"), "'config' is not JSON"),
    ("config a list", lambda s: _set(s, "config", "[1]"), "its config is not a mapping"),
    ("no weights", lambda s: _delete(s, "network"), "'network' is missing"),
    ("weights a list", lambda s: _set(s, "network", [1]), "'network' is list, expected mapping"),
    (
        "NaN weights",
        lambda s: _set(s, "network/head.0.weight", _nan(s["network"]["head.0.weight"])),
        "'network.head.0.weight' holds non-finite values",
    ),
    (
        "weights reshaped",
        lambda s: _set(s, "network/conv.0.weight", torch.zeros(8, 1, 5, 5)),
        "'network.conv.0.weight' has shape [8, 1, 5, 5], expected [8, 1, 3, 3]",
    ),
    (
        "weights as integers",
        lambda s: _set(s, "network/head.0.bias", torch.zeros(128, dtype=torch.int64)),
        "has dtype torch.int64, expected torch.float32",
    ),
    (
        "layer sizes that do not fit the weights",
        _config(lambda c: c["dqn"].update(hidden_sizes=[10**9, 10**9])),
        "'network.head.0.weight' has shape [128, 1052], expected [1000000000, 1052]",
    ),
    (
        "layer sizes that build nothing",
        _config(lambda c: c["dqn"].update(hidden_sizes=[-1])),
        "not a designrl Q-network (its recorded layer sizes do not build one",
    ),
    (
        "pooled features recorded, weights without",
        _config(lambda c: c["dqn"].update(global_pool=True)),
        "'network.head.0.weight' has shape [128, 1052], expected [128, 1084]",
    ),
    (
        "pooled features as text",
        _config(lambda c: c["dqn"].update(global_pool="yes")),
        "dqn.global_pool='yes' (true or false needed)",
    ),
    (
        "kernel as text",
        _config(lambda c: c["dqn"].update(kernel_size="3")),
        "'dqn.kernel_size' is str, expected integer",
    ),
    (
        "observation grid",
        _config(lambda c: c["train"]["terrain"]["observation"].update(shape=[50])),
        "'train.terrain.observation.shape' has 1 entries, expected 2",
    ),
    (
        "no design space",
        _config(lambda c: c.pop("design_space")),
        "'design_space' is missing",
    ),
    (
        "design space",
        _config(lambda c: c["design_space"].update(modules=["l", "l", "n"])),
        "design_space.modules must be distinct letters",
    ),
    ("episodes", lambda s: _set(s, "episodes", "many"), "'episodes' is str, expected integer"),
]


@pytest.mark.parametrize(
    ("name", "mutate", "fragment"), SELECTOR_MUTATIONS, ids=[m[0] for m in SELECTOR_MUTATIONS]
)
def test_selection_refuses_a_checkpoint_of_the_wrong_structure(
    tmp_path: Path,
    network_only: dict[str, Any],
    name: str,
    mutate: Callable[[dict[str, Any]], None],
    fragment: str,
) -> None:
    state = copy.deepcopy(network_only)
    mutate(state)
    path = tmp_path / "mutated.pt"
    save_checkpoint(state, path)
    _refused(lambda: selector_from_checkpoint(path), f"checkpoint {path}: ", fragment)


def test_selection_loads_training_and_network_only_checkpoints(
    tmp_path: Path, training_state: dict[str, Any]
) -> None:
    path = tmp_path / "trained.pt"
    save_checkpoint({k: v for k, v in training_state.items() if k != "format"}, path)
    assert selector_from_checkpoint(path).episodes == 2
    assert selector_from_checkpoint(reference_checkpoint()).episodes > 0


def test_a_pooled_network_loads_as_it_was_trained(tmp_path: Path) -> None:
    config = load_config([*TINY, "dqn.global_pool=true"])
    path = tmp_path / "pooled.pt"
    trainer = make_trainer(config, make_design_space(config), IdlePool(), path)
    trainer.save()
    network = selector_from_checkpoint(path).network
    assert network.global_pool
    terrain, state = torch.rand(3, *network.grid_shape) * 0.1, torch.rand(3, network.state_size)
    torch.testing.assert_close(network(terrain, state), trainer.learner.online(terrain, state))


def test_a_weight_averaged_checkpoint_is_checked_like_the_online_network(tmp_path: Path) -> None:
    """Selection reads the average (``dqn.weight_average``), so a broken one is refused by
    name; a run without averaging will not resume a checkpoint that has one, nor the
    other way round."""
    config = load_config([*TINY, "dqn.weight_average=0.99"])
    path = tmp_path / "averaged.pt"
    trainer = make_trainer(config, make_design_space(config), IdlePool(), path)
    trainer.save()
    state = load_checkpoint(path)
    del state["format"]
    _set(state, "learner/averaged/head.0.weight", torch.zeros(3, 3))
    broken = tmp_path / "broken.pt"
    save_checkpoint(state, broken)
    _refused(
        lambda: selector_from_checkpoint(broken),
        f"checkpoint {broken}: ",
        "'learner.averaged.head.0.weight' has shape [3, 3], expected",
    )
    plain = _fresh_trainer(tmp_path / "plain" / "checkpoint.pt")
    _refused(lambda: plain.load(path), f"checkpoint {path}: ", "'learner.averaged'")
    plain.save()
    averaging = make_trainer(config, make_design_space(config), IdlePool(), tmp_path / "a.pt")
    _refused(
        lambda: averaging.load(plain.checkpoint_path),
        f"checkpoint {plain.checkpoint_path}: ",
        "'learner.averaged' is missing",
    )


@pytest.mark.parametrize("name", ["folder.pt", "pipe.pt", "zero.pt", "pipe-link", "dangling.pt"])
def test_load_selector_takes_anything_at_the_path_as_a_checkpoint(
    tmp_path: Path, never_blocks: None, name: str
) -> None:
    """Never as an MLflow run id: no tracking store is opened (none appears in the folder)."""
    path = _special_files(tmp_path)[name]
    store = LoggerConfig(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    _refused(lambda: load_selector(str(path), store), f"checkpoint {path}: ")
    assert not (tmp_path / "mlflow.db").exists()


# -- terrain files -------------------------------------------------------------------------
def _terrain(path: Path) -> Callable[[], object]:
    return lambda: load_height_map(replace(TerrainConfig(), file=str(path)))


def test_terrain_files_that_are_not_regular_files_are_refused_unopened(
    tmp_path: Path, never_blocks: None, opened: list[str]
) -> None:
    (tmp_path / "x.npy").mkdir()
    os.mkfifo(tmp_path / "f.csv")
    (tmp_path / "z.csv").symlink_to("/dev/zero")
    (tmp_path / "u.npy").symlink_to("/dev/urandom")
    (tmp_path / "p.png").symlink_to(tmp_path / "f.csv")
    cases = {
        "x.npy": "is a directory, not a height-map file",
        "f.csv": "is a FIFO (named pipe), not a height-map file",
        "z.csv": "is a symlink to /dev/zero, a character device, not a height-map file",
        "u.npy": "is a symlink to /dev/urandom, a character device",
        "p.png": f"is a symlink to {tmp_path / 'f.csv'}, a FIFO (named pipe), not a height-map",
    }
    for name, fragment in cases.items():
        _refused(_terrain(tmp_path / name), f"terrain file {tmp_path / name}: {fragment}")
    assert opened == []


def test_a_terrain_file_over_the_size_limit_is_refused_unread(
    tmp_path: Path, opened: list[str]
) -> None:
    for name in ("big.csv", "big.npy", "big.png", "big.txt"):
        with (tmp_path / name).open("wb") as handle:
            handle.truncate(MAX_FILE_BYTES + 1)
        _refused(_terrain(tmp_path / name), "over the 256 MiB limit for a height-map file")
    assert opened == []


def test_a_text_grid_with_too_many_cells_is_refused_before_it_is_parsed(tmp_path: Path) -> None:
    path = tmp_path / "wide.csv"
    path.write_text(("0," * 999 + "0\n") * 300)
    message = _refused(
        lambda: load_height_map(replace(TerrainConfig(), file=str(path)), max_cells=100_000),
        "about 300 rows of 1000 values is over the limit of 100000 cells",
    )
    assert message.startswith(f"terrain file {path}")


def _npy_header_lies(path: Path) -> None:
    np.save(path, np.zeros((400, 100), dtype=np.float32))
    path.write_bytes(path.read_bytes()[:2000])


GARBAGE: list[tuple[str, Callable[[Path], object], str]] = [
    ("lies.npy", _npy_header_lies, "truncated: its header describes (400, 100) of float32"),
    (
        "bad-header.npy",
        lambda p: p.write_bytes(b"\x93NUMPY\x01\x00\x10\x00{'descr': ?}"),
        "not a plain numeric .npy array",
    ),
    ("zip.npy", lambda p: _zip_like_torch(p), "an .npz archive, not a single .npy array"),
    (
        "v3.npy",
        lambda p: p.write_bytes(b"\x93NUMPY\x03\x00" + b"\x00" * 64),
        "format version 3.0 is not supported",
    ),
    ("structured.npy", lambda p: np.save(p, np.zeros(4, dtype=[("a", "f4")])), "is not numeric"),
    (
        "random.npy",
        lambda p: p.write_bytes(np.random.default_rng(2).bytes(3000)),
        "not a plain numeric .npy array",
    ),
    (
        "random.png",
        lambda p: p.write_bytes(np.random.default_rng(3).bytes(3000)),
        "not a readable PNG image (not PNG data)",
    ),
    (
        "header-only.png",
        lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40),
        "not a readable PNG image (",
    ),
    (
        "random.csv",
        lambda p: p.write_bytes(np.random.default_rng(4).bytes(3000)),
        "not a numeric grid",
    ),
    ("passwd.txt", lambda p: p.write_bytes(Path("/etc/passwd").read_bytes()), "not a numeric grid"),
]


@pytest.mark.parametrize(("name", "make", "fragment"), GARBAGE, ids=[g[0] for g in GARBAGE])
def test_garbage_terrain_files_are_one_line(
    tmp_path: Path, name: str, make: Callable[[Path], object], fragment: str
) -> None:
    path = tmp_path / name
    make(path)
    _refused(_terrain(path), f"terrain file {path}: ", fragment)


# -- writing checkpoints -------------------------------------------------------------------
def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_write_that_fails_half_way_keeps_the_old_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "checkpoint.pt"
    save_checkpoint({"a": torch.arange(10)}, path)
    before = path.read_bytes()
    real_init = checkpoint_module._KeepWriteError.__init__

    class FullDisk:
        """The checkpoint's file on a disk that fills after 20 kB."""

        def __init__(self, handle: Any) -> None:
            self.handle, self.written = handle, 0

        def write(self, data: bytes) -> int:
            self.written += len(data)
            if self.written > 20_000:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return int(self.handle.write(data))

        def flush(self) -> None:
            self.handle.flush()

    def on_a_full_disk(self: Any, handle: Any) -> None:
        real_init(self, FullDisk(handle))  # type: ignore[arg-type]

    monkeypatch.setattr(checkpoint_module._KeepWriteError, "__init__", on_a_full_disk)
    with pytest.raises(OSError) as raised:
        save_checkpoint({"a": torch.zeros(100_000)}, path)
    assert raised.value.errno == errno.ENOSPC  # the disk's error, not torch's RuntimeError
    assert path.read_bytes() == before and _listing(tmp_path) == ["checkpoint.pt"]
    assert load_checkpoint(path)["a"].tolist() == list(range(10))


def test_a_full_disk_at_flush_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "report.md"
    path.write_text("old")

    def no_space(descriptor: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OSError), atomic_write(path) as temporary:
        temporary.write_text("new")
    assert path.read_text() == "old" and _listing(tmp_path) == ["report.md"]


def test_a_trainer_that_cannot_checkpoint_names_the_one_it_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "run" / "checkpoint.pt"
    trainer = _fresh_trainer(path)
    trainer.save()
    kept = path.read_bytes()

    def no_space(payload: dict[str, Any], target: Path) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("designrl.rl.trainer.save_checkpoint", no_space)
    trainer.completed = 5
    with pytest.raises(ServiceError) as raised:
        trainer.save()
    message = str(raised.value)
    assert message == (
        "could not write the checkpoint at episode 5 (No space left on device, ENOSPC); kept "
        f"the last good checkpoint {path} (episode 0): free space, then continue with "
        f"designrl train resume={path}"
    )
    assert path.read_bytes() == kept


# -- one writer ----------------------------------------------------------------------------
def test_a_second_lock_on_one_checkpoint_is_refused_until_the_first_ends(tmp_path: Path) -> None:
    target = tmp_path / "checkpoint.pt"
    with exclusive_lock(target, f"checkpoint {target}") as lock:
        assert lock.read_text().strip() == str(os.getpid())
        _refused(
            lambda: exclusive_lock(target, f"checkpoint {target}").__enter__(),
            f"checkpoint {target}: in use by another designrl train (process {os.getpid()}",
            f"lock {target}.lock",
        )
    assert not lock.exists()  # the holder removes it; a new run takes a new one
    with exclusive_lock(target, "again"):
        pass


def test_a_lock_dies_with_its_process(tmp_path: Path) -> None:
    target = tmp_path / "checkpoint.pt"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; "
            "from designrl.runtime.files import exclusive_lock; "
            "lock = exclusive_lock(Path(sys.argv[1]), 'x'); lock.__enter__(); "
            "print('held', flush=True); time.sleep(600)",
            str(target),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        _refused(lambda: exclusive_lock(target, "run").__enter__(), f"process {holder.pid}")
    finally:
        holder.kill()
        holder.wait()
    # SIGKILL ran no clean-up: the file is still there, the lock on it is gone.
    assert Path(f"{target}.lock").exists()
    with exclusive_lock(target, "after the kill"):
        pass


def test_the_checkpoint_format_is_what_this_module_writes() -> None:
    assert FORMAT == "designrl/checkpoint/1" and MAX_CHECKPOINT_BYTES == 4 << 30
