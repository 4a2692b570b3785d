"""Hypothesis strategies for fuzzing every input surface, and the tally of what they tried.

Shared by ``tests/unit/test_fuzz_inputs.py`` (config overrides, design strings, terrain
files, checkpoints, in process) and ``tests/system/test_fuzz_*.py`` (the command as a
subprocess, the explorer over HTTP). Every property runs twice: a small fixed-seed sample in
its tier's default run (``sample``), and a long run marked ``fuzz`` (``long_run``;
``make fuzz``) that tries at least 10,000 inputs in all. ``Tally`` counts the inputs each
surface tried and the distinct ways the property broke; the report at the end of the run
shows both (``register_report``).

The property everywhere: an input works, or it is refused in one line (``UsageError``, or
``designrl: error: ...`` with exit code 2, or a 4xx with a JSON error); never a traceback.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import json
import re
import string
import tempfile
import traceback
import typing
import zipfile
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

from designrl.config.docs import FieldDoc, walk
from designrl.config.loading import GROUPS, group_options
from designrl.config.schema import BOUNDS, AppConfig, Bounds
from designrl.select.reference import REFERENCE_DIR

# --------------------------------------------------------------------------------------------
# Settings and the tally
# --------------------------------------------------------------------------------------------

LONG_RUN_TARGET = 10_000  # inputs the `make fuzz` run must try across all surfaces
_HEALTH = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]


def sample(max_examples: int, fixtures: bool = False, shrink: bool = True) -> settings:
    """A fixed-seed run: the same inputs every time, nothing stored, no deadline (a loaded
    2-core machine makes timings meaningless). ``fixtures``: the test takes a
    function-scoped fixture (``capsys``) and resets it itself in every example. ``shrink``:
    off where one example costs a Hydra compose (0.2 s; shrinking one failure would take
    minutes, and a list of four overrides reads well unshrunk)."""
    health = [*_HEALTH, HealthCheck.function_scoped_fixture] if fixtures else _HEALTH
    phases = list(Phase) if shrink else [p for p in Phase if p is not Phase.shrink]
    return settings(
        max_examples=max_examples,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=health,
        print_blob=False,
        phases=phases,
    )


# The long run's marker: `pytest -m fuzz` (make fuzz) selects it, the default run skips it.
long_run = pytest.mark.fuzz


@dataclass(frozen=True)
class KnownOpen:
    """A traceback the fuzzing found in a module another engineer owns, not fixed here.

    Its regression test (``test``) reproduces it and fails until it is fixed; the properties
    count further hits instead of stopping at them, so fuzzing goes on finding new ones.
    """

    test: str  # the failing-until-fixed regression test that pins it
    error: type[BaseException]
    # File name of the innermost designrl frame it is raised from (None: the error is the
    # property's own, raised by the test for a known broken outcome).
    module: str | None

    def matches(self, error: BaseException) -> bool:
        if not isinstance(error, self.error):
            return False
        if self.module is None:
            return True
        frames = traceback.extract_tb(error.__traceback__)
        ours = [f for f in frames if "/designrl/" in f.filename]
        return bool(ours) and Path(ours[-1].filename).name == self.module


@dataclass
class Tally:
    """Inputs tried per surface, each distinct way a property broke (type and place), and
    the hits of known open findings."""

    tried: Counter[str] = field(default_factory=Counter)
    broken: dict[str, set[str]] = field(default_factory=dict)
    known: Counter[str] = field(default_factory=Counter)
    # How inputs ended, per surface (accepted, refused, exit or status codes): shows that
    # the generators reach past the first check.
    outcomes: dict[str, Counter[str]] = field(default_factory=dict)

    def outcome(self, surface: str, how: str) -> None:
        self.outcomes.setdefault(surface, Counter())[how] += 1

    @contextlib.contextmanager
    def trying(self, surface: str, known: tuple[KnownOpen, ...] = ()) -> Iterator[None]:
        """Count one input of ``surface``; a failure inside is recorded, then re-raised,
        unless it is one of the ``known`` open findings (counted, then let go)."""
        self.tried[surface] += 1
        try:
            yield
        except BaseException as error:
            if isinstance(error, KeyboardInterrupt):
                raise
            for finding in known:
                if finding.matches(error):
                    self.known[f"{finding.test}: {signature(error)}"] += 1
                    return
            self.broken.setdefault(surface, set()).add(signature(error))
            raise

    def total(self) -> int:
        return sum(self.tried.values())

    def lines(self) -> list[str]:
        lines = []
        for surface, n in sorted(self.tried.items()):
            ends = ", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.get(surface, {}).items()))
            lines.append(f"{surface}: {n} inputs" + (f" ({ends})" if ends else ""))
        target = "met" if self.total() >= LONG_RUN_TARGET else "not reached in this run"
        lines.append(f"total: {self.total()} inputs (long-run target {LONG_RUN_TARGET}: {target})")
        found = sum(len(s) for s in self.broken.values())
        lines.append(f"new tracebacks or broken properties (distinct): {found}")
        for surface, signatures in sorted(self.broken.items()):
            lines += [f"  {surface}: {s}" for s in sorted(signatures)]
        lines.append(
            f"known open findings hit (pinned by failing regression tests): {len(self.known)}"
        )
        lines += [f"  {n} x {name}" for name, n in sorted(self.known.items())]
        return lines


TALLY = Tally()


def signature(error: BaseException) -> str:
    """``Type at file:line`` of the innermost designrl (or test) frame: one per distinct bug,
    however many examples (shrinking included) hit it."""
    frames = traceback.extract_tb(error.__traceback__)
    ours = [f for f in frames if "/designrl/" in f.filename or "/tests/" in f.filename]
    where = ours[-1] if ours else (frames[-1] if frames else None)
    place = f"{Path(where.filename).name}:{where.lineno}" if where else "?"
    first = (str(error).splitlines() or [""])[0][:100]
    return f"{type(error).__name__} at {place}: {first}"


class TallyReport:
    """A pytest plugin: the tally at the end of the terminal report."""

    def pytest_terminal_summary(self, terminalreporter: pytest.TerminalReporter) -> None:
        if TALLY.tried:
            terminalreporter.section("fuzzing: inputs tried")
            for line in TALLY.lines():
                terminalreporter.write_line(line)


def register_report(config: pytest.Config) -> None:
    """Show the tally at the end of this run (once, whichever fuzz module asks first)."""
    if not config.pluginmanager.has_plugin("designrl-fuzz-tally"):
        config.pluginmanager.register(TallyReport(), "designrl-fuzz-tally")


# --------------------------------------------------------------------------------------------
# Text
# --------------------------------------------------------------------------------------------

# No NUL: no process argument, file name or HTTP header can carry one. Surrogates are left
# out by Hypothesis' default: they cannot be encoded as UTF-8.
CHARACTERS = st.characters(codec="utf-8", exclude_characters="\x00")
SPECIAL = "'\"[]{}()=,:$\\ ~+-_.#%@!?*&|;<>`^/\t\n"
WORDS = st.sampled_from(
    ["", " ", "x", "mid", "null", "None", "true", "NaN", "λ", "é", "日本", "🙂", "\u2028", "\x85",
     "\r\n", "%s", "{0}", "../", "~", "$HOME", "'", '"', "\\", "\\n", "a=b", "[", "]", "{", "}"]
)  # fmt: skip


def texts(max_size: int = 16) -> st.SearchStrategy[str]:
    """Short text: words people type, punctuation the override grammar means something by,
    and any unicode."""
    return st.one_of(
        WORDS,
        st.text(st.sampled_from(string.ascii_letters + string.digits + SPECIAL), max_size=max_size),
        st.text(CHARACTERS, max_size=max_size),
    )


# --------------------------------------------------------------------------------------------
# Config overrides
# --------------------------------------------------------------------------------------------

FIELDS: list[FieldDoc] = list(walk(AppConfig))
KEYS = [doc.key for doc in FIELDS]
PRESETS = {group: group_options(group) for group in GROUPS}


def _bounds(cls: type, prefix: str = "") -> Iterator[tuple[str, Bounds]]:
    hints = typing.get_type_hints(cls)
    for item in dataclasses.fields(cls):
        annotation = hints[item.name]
        if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
            yield from _bounds(annotation, f"{prefix}{item.name}.")
        elif BOUNDS in item.metadata:
            yield f"{prefix}{item.name}", item.metadata[BOUNDS]


BOUNDS_BY_KEY = dict(_bounds(AppConfig))

INTEGERS = st.one_of(
    st.integers(-1000, 1000),
    st.integers(-(2**70), 2**70),
    st.sampled_from([2**31 - 1, 2**31, 2**53 + 1, 2**63 - 1, 2**63, 2**64, 10**400, -(10**400)]),
)
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),  # nan, inf, -0.0, 1e+308, 5e-324
    st.floats(-10, 10).map(repr),
    st.sampled_from(
        ["1e309", "-1e309", "1e-400", ".5", "5.", "1_000", "0x10", "0o7", "0b1", "1e3", "+1",
         "--1", "NaN", "-nan", "Infinity", "-INF", "1e308", "4.9e-324", "-0", "1" * 5000]
    ),
)  # fmt: skip
BOOLS = st.sampled_from(["true", "false", "True", "FALSE", "yes", "no", "on", "off", "1", "0"])
NULLS = st.sampled_from(["null", "NULL", "~", "None", ""])
RESOLVERS = st.sampled_from(
    ["${oc.env:HOME}", "${oc.env:NO_SUCH_DESIGNRL_VARIABLE}", "${oc.env:NO_SUCH_VARIABLE,5}",
     "${hydra:runtime.cwd}", "${now:%Y}", "${nope}", "${${x}}", "\\${x}", "${.lr}", "${..seed}",
     "${oc.dict.keys:dqn}", "${oc.dict.values:dqn}", "${oc.create:{a:1}}", "${oc.deprecated:seed}",
     "${oc.decode:'[1,2'}", "${oc.decode:'{a: [1]}'}", "$", "${", "}", "${dqn}", "${terrain}",
     "${robot.chassis.mounts}", "${design_space.slots}", "${train.terrain}", "${oc.select:x,1}"]
)  # fmt: skip
SWEEPS = st.sampled_from(
    ["1,2", "a,b", "choice(1,2)", "range(0,5)", "range(1,10,2)", "interval(0,1)", "glob(*)",
     "tag(a,b)", "sort([3,1])", "shuffle([1,2])", "extend_list(1)", "str(1)", "int(1.5)",
     "float(x)", "bool(yes)", "json(1)", "1,", ",", "choice()", "range(1e9)"]
)  # fmt: skip


def _quoted(text: str) -> str:
    return f"'{text}'" if "'" not in text else f'"{text}"'


def _edges(bounds: Bounds) -> list[str]:
    """Values at and just past each declared limit (the boundary bugs live there)."""
    out: list[str] = []
    for limit in (bounds.ge, bounds.gt, bounds.le, bounds.lt):
        if limit is not None:
            out += [repr(limit), repr(limit + 1e-9), repr(limit - 1e-9)]
            if float(limit).is_integer():
                out += [str(int(limit)), str(int(limit) + 1), str(int(limit) - 1)]
    return out or ["0"]


@st.composite
def scalar_values(draw: st.DrawFn) -> str:
    """One value as typed after ``key=``: numbers of every size, text, quoted text, null,
    interpolations, sweep syntax."""
    return draw(
        st.one_of(
            INTEGERS.map(str),
            FLOATS,
            BOOLS,
            NULLS,
            texts(),
            texts().map(_quoted),
            RESOLVERS,
            st.sampled_from(KEYS).map(lambda k: f"${{{k}}}"),
            SWEEPS,
        )
    )


@st.composite
def list_values(draw: st.DrawFn, depth: int = 0) -> str:
    """``[...]``: lists of numbers and text, nested ``[[...]]``, dicts, and very deep ones."""
    if draw(st.integers(0, 20)) == 0:
        n = draw(st.integers(2, 3000))
        return "[" * n + "]" * n
    items = st.one_of(
        INTEGERS.map(str), FLOATS, BOOLS, NULLS, texts(6), texts(6).map(_quoted), RESOLVERS
    )
    if depth < 2:
        items = st.one_of(items, list_values(depth + 1), dict_values(depth + 1))
    return "[" + ",".join(draw(st.lists(items, max_size=5))) + "]"


@st.composite
def dict_values(draw: st.DrawFn, depth: int = 0) -> str:
    keys = st.one_of(st.sampled_from(["a", "x", "lr", "shape", "name", "mounts"]), texts(4))
    values = st.one_of(INTEGERS.map(str), FLOATS, texts(6), NULLS)
    if depth < 2:
        values = st.one_of(values, list_values(depth + 1))
    pairs = draw(st.lists(st.tuples(keys, values), max_size=4))
    return "{" + ",".join(f"{k}:{v}" for k, v in pairs) + "}"


# Keys naming a file, folder, run or store: the values a user (or a script) might pass.
PATH_KEYS = {
    "terrain.file", "train.terrain.file", "checkpoint", "resume", "plot", "render_file",
    "train.checkpoint_dir", "evaluation.output_dir", "logger.tracking_uri", "ray.address",
}  # fmt: skip
PATHS = st.sampled_from(
    ["", ".", "/", "..", "/dev/null", "/dev/zero", "/dev/zero.npy", "/proc/self/mem.npy",
     "/etc/passwd", "/etc/passwd.csv", "/etc", "x.npy", "x.png", "x.csv", "x.NPY", "x.tif",
     ".npy", "'~nosuchuser/x.npy'", "'~/x.npy'", "a" * 300 + ".npy", "a/" * 40 + "x.csv",
     "nothere.pt", "abc123", "0" * 32, "models:/m/1", "models:/", "runs:/x/y", "/tmp",
     "file:///etc/passwd", "http://127.0.0.1:9/x.pt", "s3://bucket/x.pt", "'\u2028.npy'",
     "'x y.npy'", "'-x.npy'"]
)  # fmt: skip


def _typed_values(doc: FieldDoc) -> st.SearchStrategy[str]:
    """Values of the key's own type, at its bounds and its default: the inputs that get past
    the type check and reach the range and cross-field rules (and, when valid, exit 0)."""
    bounds = BOUNDS_BY_KEY.get(doc.key)
    edges = st.sampled_from(_edges(bounds)) if bounds is not None else st.nothing()
    default = json.dumps(doc.default) if not isinstance(doc.default, str) else doc.default
    own = st.just(default if doc.default is not None else "null")
    kind = doc.type.split(" | ")[0]
    if doc.key in PATH_KEYS:
        return st.one_of(own, PATHS, texts())
    if kind == "int":
        typed: st.SearchStrategy[str] = st.one_of(INTEGERS.map(str), edges)
    elif kind == "float":
        typed = st.one_of(FLOATS, INTEGERS.map(str), edges)
    elif kind == "bool":
        typed = BOOLS
    elif kind.startswith("list[") and kind[5:-1] in ("int", "float"):
        number = st.sampled_from(_edges(bounds)) if bounds is not None else INTEGERS.map(str)
        typed = st.lists(st.one_of(number, FLOATS), max_size=4).map(lambda v: f"[{','.join(v)}]")
    elif kind.startswith(("list[", "dict[")):
        typed = st.one_of(list_values(), dict_values())
    elif "|" in kind:  # an option: its members, another spelling, junk
        members = kind.split("|")
        typed = st.one_of(
            st.sampled_from(members), st.sampled_from(members).map(str.upper), texts(8)
        )
    else:
        typed = texts()
    return st.one_of(own, typed)


@st.composite
def overrides(draw: st.DrawFn, fields: tuple[FieldDoc, ...] = tuple(FIELDS)) -> str:
    """One command-line override: a real key (one of ``fields``, by default every key of the
    schema) with a value of its type or of any type, an unknown key, a group preset, Hydra's
    own keys and prefixes, or no ``=``."""
    kind = draw(st.integers(0, 19))
    if kind < 10:
        doc = draw(st.sampled_from(fields))
        value = draw(
            st.one_of(_typed_values(doc), scalar_values(), list_values(), dict_values())
            if kind < 4
            else _typed_values(doc)
        )
        key = doc.key
    elif kind < 13:
        group = draw(st.sampled_from(GROUPS))
        options = PRESETS[group] or ["none"]
        value = draw(
            st.one_of(
                st.sampled_from(options),
                texts(12),
                st.lists(st.sampled_from(options), max_size=3).map(lambda v: f"[{','.join(v)}]"),
                RESOLVERS,
                NULLS,
            )
        )
        key = draw(st.sampled_from([group, f"{group}@_global_", f"{group}/{group}"]))
    elif kind < 16:
        key = draw(
            st.one_of(
                st.sampled_from(
                    ["nonsense", "dqn.nope", "dqn.lr.x", "dqn..lr", ".lr", "dqn.", "dqn[0]",
                     "design_space.slots.0.name", "design_space.slots.9.name",
                     "design_space.slots[0].name", "robot.chassis.mounts.front_left.x",
                     "robot.chassis.mounts.nowhere", "design_space.module_kinds.z",
                     "hydra.job.chdir", "hydra.run.dir", "hydra.verbose", "hydra/launcher",
                     "hydra.sweeper.params", "a b", "λ", "", "=", "-m", "--multirun"]
                ),
                texts(10),
            )
        )  # fmt: skip
        value = draw(st.one_of(scalar_values(), list_values()))
    elif kind < 18:
        return draw(st.sampled_from(["-m", "--multirun", "lwl", "--", "-", "sim", "help"]))
    else:
        return draw(texts(20))
    prefix = draw(st.sampled_from(["", "", "", "", "+", "++", "~"]))
    return f"{prefix}{key}={value}"


# Words that make the command do something else: its --help, or another --cfg.
NOT_OVERRIDES = ("-h", "--help", "--cfg")


def override_lists(
    max_size: int = 4, fields: tuple[FieldDoc, ...] = tuple(FIELDS)
) -> st.SearchStrategy[list[str]]:
    words = overrides(fields).filter(lambda word: word not in NOT_OVERRIDES)
    return st.lists(words, max_size=max_size)


COMMAND_PREFIXES = {
    # `bench <name>` and `urdf <folder>` take one word before the overrides.
    "bench": st.sampled_from(["sim", "pipeline", "select", "soak", "explore", "nothing"]),
    "urdf": st.sampled_from(["urdf", "out/urdf", "."]),
}


# --------------------------------------------------------------------------------------------
# Design strings
# --------------------------------------------------------------------------------------------


def design_texts(letters: str, slots: int, valid: tuple[str, ...] = ()) -> st.SearchStrategy[str]:
    """Strings that are designs (``valid`` ones included), almost designs (an empty slot
    where one is required, another case, a space or newline around) or anything at all."""
    own = st.text(st.sampled_from(letters), min_size=slots, max_size=slots)
    return st.one_of(
        st.sampled_from(valid) if valid else own,
        own,
        st.text(st.sampled_from(letters), max_size=slots * 3),
        own.map(str.upper),
        own.map(lambda s: f" {s}"),
        own.map(lambda s: f"{s}\n"),
        st.text(CHARACTERS, max_size=slots * 2),
        st.text(CHARACTERS, min_size=slots, max_size=slots),
        st.sampled_from(["", "-", "l" * 10_000, "lwl\x00", "ｌｗｌ", "l\u0301wl"]),
    )


# --------------------------------------------------------------------------------------------
# Terrain files
# --------------------------------------------------------------------------------------------

NPY_DTYPES = st.sampled_from(
    ["<f8", ">f8", "<f4", "<f2", "|u1", "<u2", "<u8", "<i4", ">i8", "|i1", "|b1", "<c16",
     "<M8[s]", "<m8[s]", "|S3", "<U2", "|V4"]
)  # fmt: skip


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


@st.composite
def npy_arrays(draw: st.DrawFn) -> bytes:
    """A real .npy: any dtype and shape, finite or not, small or huge values."""
    dtype = np.dtype(draw(NPY_DTYPES))
    shape = tuple(draw(st.lists(st.integers(0, 6), min_size=0, max_size=3)))
    size = int(np.prod(shape)) if shape else 1
    pool = draw(
        st.sampled_from(
            [
                [0.0, 0.05, 0.1],
                [0.0, np.nan, np.inf, -np.inf],
                [1e308, -1e308, 5.0, -5.0, 5.0000001],
                list(np.linspace(-5, 5, 7)),
                [255.0, 65535.0, 2.0**63],
            ]
        )
    )
    values = np.array(draw(st.lists(st.sampled_from(pool), min_size=size, max_size=size)))
    with np.errstate(all="ignore"):
        try:
            array = values.reshape(shape).astype(dtype)
        except (TypeError, ValueError):
            array = np.zeros(shape, dtype=dtype)
    if draw(st.booleans()):
        array = np.asfortranarray(array)
    return _npy(array)


@st.composite
def npy_headers(draw: st.DrawFn) -> bytes:
    """A .npy whose header says anything: a made-up dtype or shape, a huge array, another
    format version, and a body that is too short, too long or missing."""
    descr = draw(
        st.one_of(
            NPY_DTYPES.map(repr),
            st.sampled_from(["'O'", "'<f8", "5", "None", "[('a', '<f8')]", "'<f99'", "{}", "'x'"]),
        )
    )
    shape = draw(
        st.one_of(
            st.lists(st.integers(0, 8), max_size=3).map(lambda s: repr(tuple(s))),
            st.sampled_from(
                ["(2**40, 2**40)", "(10**20,)", "(-1, 3)", "(4096, 4097)", "(1e3,)", "[3, 3]",
                 "(3, 3", "()", "None", "(True, 2)", "('a',)", "(2**64, 2**64)"]
            ),
        )
    )  # fmt: skip
    order = draw(st.sampled_from(["False", "True", "0", "'yes'"]))
    header = f"{{'descr': {descr}, 'fortran_order': {order}, 'shape': {shape}, }}"
    header = draw(st.one_of(st.just(header), texts(40)))
    version = draw(st.sampled_from([b"\x01\x00", b"\x02\x00", b"\x03\x00", b"\x09\x09"]))
    encoded = header.encode("utf-8", "replace")
    width = 2 if version == b"\x01\x00" else 4
    pad = (-(10 + len(encoded) + 1)) % 64
    encoded = encoded + b" " * pad + b"\n"
    length = draw(st.one_of(st.just(len(encoded)), st.integers(0, 2**16 - 1)))
    prefix = b"\x93NUMPY" + version + length.to_bytes(width, "little")
    body = draw(st.binary(max_size=200))
    return prefix + encoded + body


@st.composite
def good_grids(draw: st.DrawFn) -> np.ndarray:
    """A height grid a user would give: 2-D, wide enough to reach past the start, heights of
    a few centimetres (so that files get past the checks and their readers' results are
    checked too)."""
    rows, cols = draw(st.integers(2, 30)), draw(st.integers(2, 60))
    dtype = draw(st.sampled_from(["<f8", "<f4", "|u1", "<i2", "|b1"]))
    level = draw(st.sampled_from([0.0, 0.05, 0.15, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    grid = np.random.default_rng(seed).uniform(0, level, (rows, cols))
    return grid.astype(dtype)


@st.composite
def npy_files(draw: st.DrawFn) -> bytes:
    kind = draw(st.integers(0, 6))
    if kind == 6:
        return _npy(draw(good_grids()))
    if kind <= 1:
        return draw(npy_arrays())
    if kind == 2:
        return draw(npy_headers())
    if kind == 3:  # a real array cut short, or with a byte flipped
        data = draw(npy_arrays())
        cut = draw(st.integers(0, len(data)))
        return data[:cut] if draw(st.booleans()) else _flip(data, cut)
    if kind == 4:  # an object array (a pickle) or an .npz archive under a .npy name
        if draw(st.booleans()):
            return _npy(np.array([{"a": 1}, None, "x"], dtype=object))
        buffer = io.BytesIO()
        np.savez(buffer, a=np.zeros((3, 3)))
        return buffer.getvalue()
    return b"\x93NUMPY" + draw(st.binary(max_size=100))


def _flip(data: bytes, at: int) -> bytes:
    if not data:
        return data
    at = min(at, len(data) - 1)
    return data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :]


@st.composite
def png_files(draw: st.DrawFn) -> bytes:
    """A small real image in one of PIL's modes, or the PNG signature with anything after."""
    from PIL import Image

    kind = draw(st.integers(0, 3))
    if kind <= 1:
        mode = draw(st.sampled_from(["L", "RGB", "I;16", "RGBA", "LA", "P", "1", "F"]))
        width = draw(st.one_of(st.integers(1, 12), st.integers(20, 80)))
        height = draw(st.integers(1, 12))
        image = Image.new(mode, (width, height), color=draw(st.integers(0, 255)))
        if mode == "F":
            mode = "L"  # PNG has no float mode: saved as grayscale
            image = image.convert("L")
        buffer = io.BytesIO()
        image.save(buffer, format="PNG")
        data = buffer.getvalue()
        if kind == 1:  # cut short or a byte flipped
            cut = draw(st.integers(8, len(data)))
            data = data[:cut] if draw(st.booleans()) else _flip(data, cut)
        return data
    if kind == 2:
        return b"\x89PNG\r\n\x1a\n" + draw(st.binary(max_size=200))
    return _png_chunks(draw)


def _png_chunks(draw: st.DrawFn) -> bytes:
    """A PNG made of chunks whose header claims any size, bit depth or colour type."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data)
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    width = draw(st.sampled_from([0, 1, 3, 4096, 5000, 2**31 - 1]))
    height = draw(st.sampled_from([0, 1, 3, 4096, 5000, 2**31 - 1]))
    depth = draw(st.sampled_from([1, 8, 16, 3, 0]))
    colour = draw(st.sampled_from([0, 2, 3, 4, 6, 5]))
    header = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    body = zlib.compress(draw(st.binary(max_size=64)))
    extra = draw(st.sampled_from([b"", chunk(b"tEXt", b"k\x00v"), chunk(b"zTXt", b"k\x00\x00x")]))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + extra + chunk(b"IDAT", body)


NUMBER_WORDS = st.sampled_from(
    ["0", "0.1", "-0.05", "1e999", "-1e999", "nan", "inf", "1e-999", "0x1", "1_0", "+.5", "5.",
     "1e5", "4.9", "5.1", "low", "", " ", "#", "1,", "\u00a0", "١", "0.1.2", "'1'", "1" * 400]
)  # fmt: skip


@st.composite
def text_grids(draw: st.DrawFn) -> bytes:
    """Text height grids: numbers, words, ragged rows, blank lines, other separators."""
    kind = draw(st.integers(0, 4))
    if kind == 4:
        grid = [[f"{v:.3f}" for v in row] for row in draw(good_grids()).astype(float)]
    elif kind == 0:
        rows, cols = draw(st.integers(0, 6)), draw(st.integers(0, 6))
        cell = st.floats(-1, 1).map(lambda v: f"{v:.3f}")
        grid = [[draw(cell) for _ in range(cols)] for _ in range(rows)]
    elif kind == 1:
        grid = draw(st.lists(st.lists(NUMBER_WORDS, max_size=5), max_size=6))
    elif kind == 2:
        return draw(st.text(CHARACTERS, max_size=200)).encode()
    else:
        return draw(st.binary(max_size=200))
    separator = draw(st.sampled_from([",", " ", "\t", ";", ", ", ",,"]))
    newline = draw(st.sampled_from(["\n", "\r\n", "\r", "\n\n"]))
    return newline.join(separator.join(row) for row in grid).encode()


@functools.cache
def measured_file(suffix: str) -> bytes:
    """A small valid point cloud or GeoTIFF of a 2 x 1 m patch with a step, written by the
    library that reads the format: the seed the mutations below start from."""
    from tests.scans import write_geotiff, write_las, write_pcd, write_ply

    rng = np.random.default_rng(0)
    points = rng.random((600, 3)) * [2.0, 1.0, 0.0]
    points[:, 2] = np.where(points[:, 0] > 1.2, 0.05, 0.0) + rng.normal(0, 0.002, 600)
    writers = {".ply": write_ply, ".pcd": write_pcd, ".las": write_las, ".laz": write_las}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"seed{suffix}"
        if suffix in writers:
            writers[suffix](points, path)
        else:
            write_geotiff(np.where(np.arange(40) > 24, 0.05, 0.0)[None, :] * np.ones((20, 1)), path)
        return path.read_bytes()


@st.composite
def mutated(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` as it is, cut short, with a run of bytes overwritten, or with one number of
    its text header changed (a PLY or PCD header that claims another count or type)."""
    kind = draw(st.sampled_from(["same", "cut", "overwrite", "header"]))
    if kind == "cut":
        return data[: draw(st.integers(0, len(data)))]
    if kind == "overwrite":
        start = draw(st.integers(0, len(data)))
        patch = draw(st.binary(min_size=1, max_size=16))
        return data[:start] + patch + data[start + len(patch) :]
    if kind == "header":
        numbers = [m for m in re.finditer(rb"\b\d+\b", data[:400])]
        if numbers:
            number = draw(st.sampled_from(numbers))
            value = draw(st.sampled_from([b"0", b"1", b"3", b"99999999", b"-1", b"4294967296"]))
            return data[: number.start()] + value + data[number.end() :]
    return data


MEASURED_SUFFIXES = [".ply", ".pcd", ".las", ".laz", ".tif"]
SUFFIXES = [".npy", ".png", ".csv", ".txt", *MEASURED_SUFFIXES]


@st.composite
def terrain_files(draw: st.DrawFn) -> tuple[str, bytes]:
    """(suffix, contents): each format's generator under its own suffix mostly, any bytes or
    another format's contents under any suffix sometimes."""
    suffix = draw(st.sampled_from([*SUFFIXES, ".NPY", ".Png", ".CSV"]))
    own = {".npy": npy_files(), ".png": png_files(), ".csv": text_grids(), ".txt": text_grids()}
    own |= {s: mutated(measured_file(s)) for s in MEASURED_SUFFIXES}
    if draw(st.integers(0, 4)) == 0:
        data = draw(st.one_of(st.binary(max_size=300), *own.values()))
    else:
        data = draw(own[suffix.lower()])
    return suffix, data


# --------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------


def _json_containers(children: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """JSON arrays and objects of ``children`` (a named function: Hypothesis cannot see the
    argument used inside a lambda that ruff wraps in parentheses, and warns)."""
    return st.lists(children, max_size=3) | st.dictionaries(
        st.text(max_size=6), children, max_size=3
    )


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True)
    | st.text(CHARACTERS, max_size=8),
    _json_containers,
    max_leaves=8,
)
# Sizes a hostile checkpoint may claim that still build a small network: the fuzzer must not
# exhaust this shared machine's memory (a network of any size is a separate finding).
SMALL_SIZES = st.one_of(
    st.integers(-3, 12), st.sampled_from([0, -1, 1.5, "8", None, True, [], 4096, 10**12])
)


@st.composite
def config_mutations(draw: st.DrawFn, config: dict[str, Any]) -> dict[str, Any]:
    """The recorded training config with a few of its entries dropped, retyped or resized."""
    config = json.loads(json.dumps(config))
    paths = [
        ("dqn",), ("dqn", "conv_channels"), ("dqn", "kernel_size"), ("dqn", "hidden_sizes"),
        ("dqn", "height_scale"), ("train",), ("train", "terrain"),
        ("train", "terrain", "observation"), ("train", "terrain", "observation", "shape"),
        ("train", "terrain", "observation", "x_range"), ("train", "terrain", "max_block_height"),
        ("design_space",), ("design_space", "modules"), ("design_space", "slots"),
        ("design_space", "module_kinds"), ("design_space", "empty_module"),
        ("design_space", "required"), ("design_space", "name"),
    ]  # fmt: skip
    for path in draw(st.lists(st.sampled_from(paths), min_size=1, max_size=3)):
        parent = config
        for key in path[:-1]:
            parent = parent.get(key) if isinstance(parent, dict) else None
        if not isinstance(parent, dict):
            continue
        key = path[-1]
        if key in ("conv_channels", "hidden_sizes", "shape"):
            new: Any = draw(st.one_of(st.lists(SMALL_SIZES, max_size=3), SMALL_SIZES))
        elif key in ("kernel_size",):
            new = draw(SMALL_SIZES)
        else:
            new = draw(st.one_of(JSON_VALUES, st.just("__drop__")))
        if new == "__drop__":
            parent.pop(key, None)
        else:
            parent[key] = new
    return config


def tensor_mutations(tensor: Any) -> st.SearchStrategy[Any]:
    """A weight tensor replaced: another shape or dtype, NaN/inf, a scalar, not a tensor."""
    import torch

    shape = tuple(tensor.shape)
    return st.one_of(
        st.just(torch.full(shape, float("nan"))),
        st.just(torch.full(shape, float("inf"))),
        st.just(torch.full(shape, 1e38)),
        st.just(torch.zeros(shape, dtype=torch.float64)),
        st.just(torch.zeros(shape, dtype=torch.int64)),
        st.just(torch.zeros(shape, dtype=torch.bool)),
        st.just(torch.zeros(shape, dtype=torch.complex64)),
        st.just(torch.zeros(shape, dtype=torch.float16)),
        st.just(torch.zeros(shape[::-1])),
        st.just(torch.zeros((*shape, 1))),
        st.just(torch.zeros(())),
        st.just(torch.zeros(0)),
        JSON_VALUES,
    )


@st.composite
def checkpoint_payloads(draw: st.DrawFn, base: dict[str, Any]) -> Any:
    """A checkpoint payload (as ``save_checkpoint`` takes it) mutated: keys dropped or
    retyped, the recorded config changed, weights reshaped or poisoned, the training-run
    layout (``learner.online``, ``counters``) instead of the network-only one."""
    payload = dict(base)
    if draw(st.integers(0, 3)) == 0:  # the training checkpoint's layout
        payload["learner"] = {"online": payload.pop("network")}
        payload["counters"] = draw(
            st.one_of(
                st.just({"completed": 3}),
                st.dictionaries(st.sampled_from(["completed", "x"]), JSON_VALUES, max_size=2),
                JSON_VALUES,
            )
        )
    for _ in range(draw(st.integers(1, 3))):
        what = draw(st.integers(0, 6))
        if what == 0:  # drop a key
            if payload:
                payload.pop(draw(st.sampled_from(sorted(payload))), None)
        elif what == 1:  # another value for a key
            key = draw(st.sampled_from([*sorted(payload), "format", "episodes", "run_id"]))
            payload[key] = draw(JSON_VALUES)
        elif what == 2 and isinstance(payload.get("config"), str):
            try:
                recorded = json.loads(payload["config"])
            except ValueError:
                continue
            if isinstance(recorded, dict):
                payload["config"] = json.dumps(draw(config_mutations(recorded)))
        elif what == 3:
            weights = payload.get("network")
            if weights is None and isinstance(payload.get("learner"), dict):
                weights = payload["learner"].get("online")
            if isinstance(weights, dict) and weights:
                weights = dict(weights)
                name = draw(st.sampled_from(sorted(weights)))
                if draw(st.integers(0, 4)) == 0:
                    weights.pop(name)
                elif hasattr(weights[name], "shape"):
                    weights[name] = draw(tensor_mutations(weights[name]))
                if "network" in payload:
                    payload["network"] = weights
                else:
                    payload["learner"] = {**payload["learner"], "online": weights}
        elif what == 4:
            payload["config"] = draw(st.one_of(JSON_VALUES, texts(20), JSON_VALUES.map(json.dumps)))
        elif what == 5:
            payload["episodes"] = draw(st.one_of(JSON_VALUES, st.sampled_from([1e309, -1, 2**70])))
        else:
            payload["format"] = draw(
                st.one_of(st.just("designrl/checkpoint/2"), st.just("designrl/checkpoint/1"))
            )
    if draw(st.integers(0, 9)) == 0:  # not a dict at all
        return draw(st.one_of(JSON_VALUES, st.just([payload])))
    return payload


@st.composite
def zip_files(draw: st.DrawFn, valid: bytes) -> bytes:
    """A zip archive like torch's, with members renamed, dropped, replaced or added."""
    with zipfile.ZipFile(io.BytesIO(valid)) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    names = sorted(members)
    for _ in range(draw(st.integers(1, 3))):
        what = draw(st.integers(0, 3))
        name = draw(st.sampled_from(names))
        if what == 0:
            members.pop(name, None)
        elif what == 1:
            members[name] = draw(st.binary(max_size=200))
        elif what == 2 and name in members:
            members[name] = members[name][: draw(st.integers(0, len(members[name])))]
        else:
            prefix = names[0].split("/", 1)[0]
            extra = draw(st.sampled_from(["data.pkl", "data/0", "byteorder", "version", "x"]))
            members[f"{prefix}/{extra}"] = draw(st.binary(max_size=100))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


# --------------------------------------------------------------------------------------------
# HTTP requests to the explorer
# --------------------------------------------------------------------------------------------

API_PATHS = ["select", "upload", "simulate", "check", "stop", "checkpoint", "info", "health"]


def json_bodies() -> st.SearchStrategy[Any]:
    """Request bodies: the fields each endpoint reads with values of every JSON type, and
    any JSON at all."""
    number = st.one_of(
        st.floats(-1, 10),
        st.integers(-10, 10),
        st.sampled_from([0, 0.03, 0.2, 0.3, 8, 2**31 - 1, 2**31, 2**53 + 1, 10**30, 1e308]),
        st.sampled_from([-0.0, 1e-320, 10**400]),
    )
    value = st.one_of(number, JSON_VALUES, st.sampled_from(["NaN", "Infinity", "0.1", "lwl"]))
    fields = st.fixed_dictionaries(
        {},
        optional={
            "height": value,
            "density": value,
            "seed": value,
            "release": st.one_of(st.booleans(), value),
            "design": st.one_of(design_texts("lwn", 3), value),
            "checkpoint": st.one_of(
                st.sampled_from(
                    ["", " ", "/no/such.pt", "~nosuchuser/x.pt", "~/x.pt", "/", ".", "/dev/null",
                     "/proc/self/environ", "a" * 5000, "models:/m/1", "\u2028.pt", "/dev/zero",
                     "/dev/stdin", "/proc/self/fd/0", "/dev/tty", "/tmp", "/etc/passwd",
                     str(REFERENCE_DIR / "q_network.pt"), str(REFERENCE_DIR / "provenance.json"),
                     str(REFERENCE_DIR), f"{REFERENCE_DIR}/../reference_network/q_network.pt"]
                ),
                texts(20),
                value,
            ),
            "request": value,
        },
    )  # fmt: skip
    return st.one_of(fields, JSON_VALUES)


@st.composite
def good_bodies(draw: st.DrawFn, endpoint: str) -> Any:
    """What the page itself sends to ``endpoint`` (a slider position inside its range, a
    design, the shipped checkpoint), at times with one field replaced: the requests that get
    past the checks and reach course generation, the sampling tree and the live view."""
    if endpoint == "select":
        body: dict[str, Any] = {
            "height": draw(st.floats(0, 0.2)),
            "density": draw(st.floats(0.3, 8)),
            "seed": draw(st.integers(0, 2**31 - 1)),
            "release": draw(st.sampled_from([False, False, False, True])),
        }
    elif endpoint == "simulate":
        body = {"design": draw(st.text(st.sampled_from("lwn"), min_size=3, max_size=3))}
    elif endpoint == "checkpoint":
        body = {"checkpoint": str(REFERENCE_DIR / "q_network.pt")}
    else:
        body = {}
    if body and draw(st.integers(0, 3)) == 0:
        body[draw(st.sampled_from(sorted(body)))] = draw(JSON_VALUES)
    return body


def good_uploads() -> st.SearchStrategy[tuple[str, bytes]]:
    """(name, contents) of a height map the page would upload: a .csv or .npy grid."""

    def encode(grid: np.ndarray, suffix: str) -> tuple[str, bytes]:
        if suffix == ".npy":
            return "map.npy", _npy(grid)
        text = "\n".join(",".join(f"{v:.3f}" for v in row) for row in grid.astype(float))
        return f"map{suffix}", text.encode()

    return st.builds(encode, good_grids(), st.sampled_from([".npy", ".csv", ".txt"]))


def raw_bodies() -> st.SearchStrategy[bytes]:
    """Bodies that are not JSON, or JSON the decoder must not accept (NaN, deep nesting)."""
    return st.one_of(
        st.binary(max_size=200),
        st.sampled_from(
            [b"", b"{", b"{not json", b'{"height": NaN}', b'{"height": Infinity}', b"\xff\xfe",
             b"[" * 30_000 + b"]" * 30_000, b'{"a":' * 10_000 + b"1" + b"}" * 10_000,
             b'{"height": 1' + b"0" * 5000 + b"}", b'{"seed": 1e999}', b"null", b"[]", b"1",
             b'"text"', b'{"height": 0.1, "height": 0.2}']
        ),
        st.text(CHARACTERS, max_size=100).map(lambda s: s.encode()),
    )  # fmt: skip


def upload_names() -> st.SearchStrategy[str]:
    return st.one_of(
        st.sampled_from(["map.npy", "map.png", "map.csv", "map.txt", "map.tif", "map", ".npy",
                         "../../etc/x.csv", "a/b.csv", "C:\\x.csv", "x" * 300 + ".csv", "λ.csv",
                         "map.CSV", "map.npy.exe", "map.csv\u2028", "%00.csv"]),
        texts(12).map(lambda s: f"{s}.csv"),
        texts(12),
    )  # fmt: skip


QUERY_NUMBERS = st.one_of(
    st.sampled_from(["", "0.05", "0.1", "1", "-1", "0", "nan", "inf", "1e308", "1e-320", "x",
                     "1" * 400, "0x10", " 1", "1,2"]),
    texts(6),
)  # fmt: skip
