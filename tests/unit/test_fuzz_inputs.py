"""Property-based fuzzing of every input read in process: command-line overrides (through
``main(... --cfg job)`` and ``load_config``), design strings, terrain files and checkpoints.

Each input either works (exit 0 and YAML, a valid object) or is refused in exactly one line
(``UsageError``; ``designrl: error: ...`` on stderr with exit code 2); no traceback, and
nothing written. Each property runs as a small fixed-seed sample here and as a long run
marked ``fuzz`` (``make fuzz``); ``tests/fuzz_strategies.py`` generates the inputs and
tallies them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml
from hypothesis import given
from hypothesis import strategies as st

from designrl.apps.cli import main
from designrl.apps.help import COMMANDS
from designrl.config.loading import load_config
from designrl.config.schema import AppConfig, TerrainConfig
from designrl.errors import UsageError
from designrl.rl.checkpoint import load_checkpoint, save_checkpoint, to_safe
from designrl.rl.network import QNetwork
from designrl.select.reference import reference_checkpoint
from designrl.select.sampling import rank_by_estimate, sampling_tree
from designrl.select.selector import TrainedSelector, selector_from_checkpoint
from designrl.sim.design import Design, DesignSpace
from designrl.sim.terrain import HeightMap, load_height_map, observation_grid
from tests.fuzz_strategies import (
    COMMAND_PREFIXES,
    TALLY,
    checkpoint_payloads,
    design_texts,
    long_run,
    override_lists,
    register_report,
    sample,
    terrain_files,
    zip_files,
)


@pytest.fixture(scope="module", autouse=True)
def _tally_report(request: pytest.FixtureRequest) -> None:
    register_report(request.config)


@pytest.fixture(autouse=True)
def _denormals_back() -> Iterator[None]:
    """Loading a selector flushes denormals process-wide (``torch.set_flush_denormal``);
    Hypothesis cannot draw floats in that state, so every test here undoes it."""
    yield
    torch.set_flush_denormal(False)


def assert_one_line(message: str) -> None:
    """A refusal people read: one non-empty line."""
    assert message.strip() and len(message.splitlines()) == 1, repr(message)


@contextlib.contextmanager
def empty_folder() -> Iterator[Path]:
    """A fresh working folder per example (pytest's tmp_path is one per test, not per
    example), which must still be empty afterwards."""
    with tempfile.TemporaryDirectory(prefix="designrl-fuzz-") as folder, contextlib.chdir(folder):
        yield Path(folder)
        assert os.listdir(folder) == [], f"written: {os.listdir(folder)}"


# --------------------------------------------------------------------------------------------
# Command-line overrides
# --------------------------------------------------------------------------------------------


@st.composite
def command_lines(draw: st.DrawFn) -> tuple[str, list[str]]:
    command = draw(st.sampled_from(list(COMMANDS)))
    words = []
    if command in COMMAND_PREFIXES and draw(st.booleans()):
        words.append(draw(COMMAND_PREFIXES[command]))
    return command, [*words, *draw(override_lists())]


def check_cfg_job(capsys: pytest.CaptureFixture[str], command: str, args: list[str]) -> None:
    """``designrl <command> ARGS --cfg job``: YAML and exit 0, or one line and exit 2."""
    with TALLY.trying("cli --cfg job"):
        capsys.readouterr()
        with empty_folder():
            code = main([command, *args, "--cfg", "job"])
        out, err = capsys.readouterr()
        TALLY.outcome("cli --cfg job", f"exit {code}")
        if code == 0:
            assert err == "", err
            assert isinstance(yaml.safe_load(out), dict), out[:500]
        else:
            assert code == 2, (code, err[-2000:])
            assert out == "", out[:500]
            assert_one_line(err)
            assert err.startswith("designrl: error: ") and err.endswith("\n"), err


@sample(10, fixtures=True, shrink=False)
@given(command_lines())
def test_overrides_through_the_command_line(
    capsys: pytest.CaptureFixture[str], line: tuple[str, list[str]]
) -> None:
    check_cfg_job(capsys, *line)


@long_run
@sample(1500, fixtures=True, shrink=False)
@given(command_lines())
def test_long_overrides_through_the_command_line(
    capsys: pytest.CaptureFixture[str], line: tuple[str, list[str]]
) -> None:
    check_cfg_job(capsys, *line)


def check_load_config(overrides: list[str]) -> None:
    """``load_config``: the typed config, or one ``UsageError``."""
    with TALLY.trying("load_config"), empty_folder():
        try:
            config = load_config(overrides)
        except UsageError as error:
            TALLY.outcome("load_config", "refused")
            assert_one_line(str(error))
        else:
            TALLY.outcome("load_config", "accepted")
            assert isinstance(config, AppConfig)


@sample(6, shrink=False)
@given(override_lists())
def test_overrides_through_load_config(overrides: list[str]) -> None:
    check_load_config(overrides)


@long_run
@sample(800, shrink=False)
@given(override_lists())
def test_long_overrides_through_load_config(overrides: list[str]) -> None:
    check_load_config(overrides)


@pytest.mark.parametrize(
    "overrides",
    [
        ["dqn.conv_channels=[[1]]"],  # OmegaConf lets a nested list into list[int]
        ["dqn.conv_channels=" + "[" * 1000 + "]" * 1000],  # RecursionError in Hydra's parser
        ["train.terrain=${dqn}"],  # an interpolation to a section of another type
        ["design_space.slots=${dqn.conv_channels}"],
        ["robot.chassis.mounts.front_left=${dqn}"],
        ["dqn.conv_channels=${terrain.observation}"],
        ["robot.chassis.mass=" + "1" * 400],  # OverflowError: too large for a float
        ["+=${train.terrain.name}"],  # an AssertionError inside Hydra
        ["+hydra/launcher=[M,M,'',2147483648]"],  # a TypeError inside Hydra
    ],
    ids=[
        "nested-list",
        "deep-brackets",
        "section-type",
        "slots-type",
        "mount-type",
        "list-type",
        "float-overflow",
        "hydra-assert",
        "hydra-type-error",
    ],
)
def test_overrides_that_once_raised_are_one_line_now(overrides: list[str]) -> None:
    """Found by the properties above; each raised a traceback (TypeError, RecursionError,
    AttributeError, OverflowError, AssertionError) or slipped a wrong type through to the
    commands."""
    with pytest.raises(UsageError) as refused:
        load_config(overrides)
    assert_one_line(str(refused.value))


@pytest.mark.parametrize(
    "overrides",
    [
        ["terrain.length=1000", "terrain.min_block_distance=[0.05,0.05]"],
        [
            "train.terrain.length=1000",
            "train.terrain.width=1000",
            "train.terrain.cell_size=0.25",
            "train.terrain.min_block_distance=[0.05,1.0]",
        ],
    ],
    ids=["select-course", "training-courses"],
)
def test_a_course_too_dense_to_generate_is_refused(overrides: list[str]) -> None:
    """Each of these was a valid config whose course generation runs for hours (1.6 million
    Poisson-disc blocks) or allocates gigabytes (a 1000 x 1000 m grid at 3.5 cm); the block
    count is bounded now, and a course at the limit is still accepted."""
    with pytest.raises(UsageError) as refused:
        load_config(overrides)
    assert_one_line(str(refused.value))
    assert "blocks, over the limit of 100000" in str(refused.value)
    load_config(["terrain.length=100", "terrain.width=10", "terrain.min_block_distance=[0.1,1]"])


# --------------------------------------------------------------------------------------------
# Design strings
# --------------------------------------------------------------------------------------------


@functools.cache
def design_space(name: str) -> DesignSpace:
    return DesignSpace.from_config(load_config([f"design_space={name}"]).design_space)


@st.composite
def designs(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(["symmetric", "asymmetric"]))
    space = design_space(name)
    valid = tuple(str(d) for d in space.valid_designs())
    return name, draw(design_texts("".join(space.modules), space.n_slots, valid))


def check_design(name: str, text: str) -> None:
    """``parse``: a valid design that prints as the text it came from, or one UsageError."""
    space = design_space(name)
    with TALLY.trying("design strings"):
        try:
            design = space.parse(text)
        except UsageError as error:
            TALLY.outcome("design strings", "refused")
            assert_one_line(str(error))
        else:
            TALLY.outcome("design strings", "accepted")
            assert isinstance(design, Design) and space.is_valid(design)
            assert str(design) == text and space.parse(str(design)) == design
            assert design in space.valid_designs()


@sample(150)
@given(designs())
def test_design_strings(design: tuple[str, str]) -> None:
    check_design(*design)


@long_run
@sample(3000)
@given(designs())
def test_long_design_strings(design: tuple[str, str]) -> None:
    check_design(*design)


# --------------------------------------------------------------------------------------------
# Terrain files
# --------------------------------------------------------------------------------------------


@functools.cache
def base_terrain() -> TerrainConfig:
    return load_config([]).terrain


# (file_cell_size, file_height_scale, x_start): the defaults half the time, else the
# schema's extremes (a course that misses the start, heights scaled past 5 m).
FILE_SETTINGS = st.one_of(
    st.just((0.05, 1.0, -1.0)),
    st.tuples(
        st.sampled_from([0.05, 0.005, 10.0, 1e-3]),
        st.sampled_from([1.0, 0.01, 1000.0]),
        st.sampled_from([-1.0, 0.0, -1000.0, 1000.0, -0.01]),
    ),
)


def check_terrain_file(file: tuple[str, bytes], settings: tuple[float, float, float]) -> None:
    """``load_height_map``: a finite 2-D height map the network can look at, or one
    UsageError; the file is only read."""
    suffix, data = file
    cell_size, height_scale, x_start = settings
    with TALLY.trying("terrain files"), tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"map{suffix}"
        path.write_bytes(data)
        config = dataclasses.replace(
            base_terrain(),
            file=str(path),
            file_cell_size=cell_size,
            file_height_scale=height_scale,
            x_start=x_start,
        )
        try:
            height_map = load_height_map(config)
        except UsageError as error:
            TALLY.outcome("terrain files", "refused")
            assert_one_line(str(error))
        else:
            TALLY.outcome("terrain files", "accepted")
            assert isinstance(height_map, HeightMap)
            assert height_map.heights.ndim == 2 and min(height_map.shape) >= 2
            assert np.all(np.isfinite(height_map.heights))
            grid = observation_grid(height_map, config.observation)
            assert grid.shape == tuple(config.observation.shape) and np.all(np.isfinite(grid))
        assert os.listdir(folder) == [path.name]
        assert path.read_bytes() == data


@sample(150)
@given(terrain_files(), FILE_SETTINGS)
def test_terrain_files(file: tuple[str, bytes], settings: tuple[float, float, float]) -> None:
    check_terrain_file(file, settings)


@long_run
@sample(3000)
@given(terrain_files(), FILE_SETTINGS)
def test_long_terrain_files(file: tuple[str, bytes], settings: tuple[float, float, float]) -> None:
    check_terrain_file(file, settings)


def test_an_npy_header_shorter_than_its_text_is_refused(tmp_path: Path) -> None:
    """Found by test_long_terrain_files: a .npy whose header-length field (here 1) is shorter
    than its header text made numpy's header parser raise tokenize.TokenError, which
    ``load_height_map`` let out as a traceback (terrain.py refuses it now)."""
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (), }" + b" " * 10 + b"\n"
    path = tmp_path / "map.npy"
    path.write_bytes(b"\x93NUMPY\x01\x00\x01\x00" + header)
    with pytest.raises(UsageError) as refused:
        load_height_map(dataclasses.replace(base_terrain(), file=str(path)))
    assert_one_line(str(refused.value))


# --------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------


@functools.cache
def tiny_payload() -> dict[str, Any]:
    """A network-only checkpoint in the layout ``select.reference.export_network`` writes: the
    reference network's recorded config, shrunk to a 8 x 4 grid, one conv layer of 2
    channels, one hidden layer of 4 and one head, with a fresh network of that shape."""
    payload = load_checkpoint(reference_checkpoint())
    config = json.loads(payload["config"])
    config["dqn"].update(conv_channels=[2], hidden_sizes=[4], kernel_size=3, heads=1)
    config["train"]["terrain"]["observation"]["shape"] = [8, 4]
    space = design_space("symmetric")
    torch.manual_seed(0)
    network = QNetwork([8, 4], space.state_size, space.n_modules, [2], 3, [4], 0.1)
    return {
        "format": payload["format"],
        "config": json.dumps(config),
        "design_space": payload["design_space"],
        "observation": {**payload["observation"], "shape": [8, 4]},
        "network": {k: v.clone() for k, v in network.state_dict().items()},
        "episodes": 3,
        "run_id": "",
    }


@functools.cache
def tiny_checkpoint_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "tiny.pt"
        payload = dict(tiny_payload())
        payload.pop("format")
        save_checkpoint(payload, path)
        return path.read_bytes()


def check_checkpoint(data: bytes) -> None:
    """``selector_from_checkpoint``: a selector that can rank designs, or one UsageError."""
    with TALLY.trying("checkpoints"), tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "checkpoint.pt"
        path.write_bytes(data)
        try:
            selector = selector_from_checkpoint(path)
        except UsageError as error:
            TALLY.outcome("checkpoints", "refused")
            assert_one_line(str(error))
        else:
            TALLY.outcome("checkpoints", "accepted")
            assert isinstance(selector, TrainedSelector)
            # What `select` does next: the sampling tree and the exhaustive ranking.
            grid = np.zeros(tuple(selector.observation.shape), dtype=np.float32)
            ranked, _ = sampling_tree(selector.network, selector.space, grid, 8)
            assert ranked or selector.space.valid_designs()
            assert rank_by_estimate(selector.network, selector.space, grid)
        finally:
            torch.set_flush_denormal(False)  # for the next example's floats (_denormals_back)
        assert os.listdir(folder) == [path.name]


def _saved(payload: Any) -> bytes:
    buffer = io.BytesIO()
    torch.save(to_safe(payload), buffer)
    return buffer.getvalue()


@st.composite
def checkpoint_files(draw: st.DrawFn) -> bytes:
    """A mutated payload saved as torch saves it, or the bytes of a good file mutated: a
    zip with members dropped or replaced, cut short, a byte flipped, or any bytes."""
    kind = draw(st.integers(0, 9))
    if kind < 6:
        return _saved(draw(checkpoint_payloads(tiny_payload())))
    valid = tiny_checkpoint_bytes()
    if kind < 8:
        return draw(zip_files(valid))
    if kind == 8:
        cut = draw(st.integers(0, len(valid)))
        flipped = bytearray(valid)
        flipped[min(cut, len(valid) - 1)] ^= 0xFF
        return valid[:cut] if draw(st.booleans()) else bytes(flipped)
    return draw(st.binary(max_size=300))


def test_the_tiny_checkpoint_loads_and_ranks() -> None:
    """The base every mutation starts from is itself a good checkpoint."""
    check_checkpoint(tiny_checkpoint_bytes())
    check_checkpoint(_saved(tiny_payload()))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "tiny.pt"
        path.write_bytes(tiny_checkpoint_bytes())
        assert selector_from_checkpoint(path).episodes == 3


@sample(60)
@given(checkpoint_files())
def test_checkpoints(data: bytes) -> None:
    check_checkpoint(data)


@long_run
@sample(2500)
@given(checkpoint_files())
def test_long_checkpoints(data: bytes) -> None:
    check_checkpoint(data)
