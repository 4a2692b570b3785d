"""A store of simulation results that outlives one command: a SQLite file keyed by what a
result depends on, so that evaluating a second checkpoint on the same courses (or ranking
a course again) runs no simulation.

A result depends only on (design, course, trial seed, number of trials, and the config the
simulator is built from); see ``Simulator.simulate``. Trials draw their perturbations from
one generator in order, so the first ``n`` trials of a longer run with the same seed are
the ``n``-trial result: the store keeps the longest run of each (design, course, seed) and
answers any shorter request with its prefix.

Two processes may read and write one store at once: SQLite's write-ahead log lets readers
go on while one writer commits, and a writer waits (``busy_timeout``) for another's commit
instead of failing. Each write is one short transaction. The store is a local file: SQLite
locking is not to be trusted on network filesystems, so a cluster's evaluations each keep
their own, or share one from the machine that runs ``evaluate``.

The key includes ``SIMULATION_REVISION``: bump it when a change to the simulator, the robot
builder or the controller changes what a trial returns, so old results are not reused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from designrl.errors import UsageError, first_line
from designrl.sim.controllers import controller_identity
from designrl.sim.design import sides_alike
from designrl.sim.factory import SimulatorSections
from designrl.sim.simulator import SimulationResult, TrialResult

SIMULATION_REVISION = 4
# 4: a robot that has run trials is loaded afresh for the next call (results no longer
#    depend on what the worker simulated before; a call in a fresh world is unchanged).
# 2: a design whose sides differ also steers by its lateral offset's integral.
INDEPENDENT_SIDES_REVISION = 2
BUSY_TIMEOUT_MS = 60_000

_SCHEMA = """
CREATE TABLE IF NOT EXISTS results (
    simulator TEXT NOT NULL,
    course TEXT NOT NULL,
    design TEXT NOT NULL,
    seed INTEGER NOT NULL,
    trials INTEGER NOT NULL,
    distances TEXT NOT NULL,
    failures TEXT NOT NULL,
    attempts TEXT NOT NULL,
    PRIMARY KEY (simulator, course, design, seed)
)
"""


_COLUMNS = ("simulator", "course", "design", "seed", "trials", "distances", "failures", "attempts")


def open_store(enabled: bool, path: Path, setting: str) -> ResultStore:
    """The configured store: ``NoCache`` when disabled, else the SQLite file at ``path``; a
    path that cannot hold one is refused in one line naming ``setting`` (the config key)."""
    if not enabled:
        return NoCache()
    try:
        return SimulationCache(path)
    except (OSError, sqlite3.Error) as error:
        raise UsageError(
            f"{setting}={path}: cannot open the simulation cache there ({first_line(error)}); "
            "give a writable path to a SQLite file, or turn the cache off"
        ) from None


def close_store(store: ResultStore) -> None:
    if isinstance(store, SimulationCache):
        store.close()


def simulator_key(config: SimulatorSections) -> str:
    """A hash of everything a trial's outcome depends on besides design, course and seed."""
    settings = {
        "design_space": dataclasses.asdict(config.design_space),
        "robot": dataclasses.asdict(config.robot),
        "sim": dataclasses.asdict(config.sim),
        # A learned policy by its file's hash (what drives), not by its path.
        "controller": controller_identity(config.controller),
    }
    revision: dict[str, int] = {"revision": SIMULATION_REVISION}
    if not sides_alike(config.design_space.slots, config.robot.chassis.mounts):
        # Designs whose sides differ only exist here: their own revision, so a change to how
        # they drive leaves the mirrored spaces' results (and keys) as they are.
        revision["independent_sides_revision"] = INDEPENDENT_SIDES_REVISION
    text = json.dumps({**revision, **settings}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


@dataclass(frozen=True)
class CacheKey:
    """Where one (design, course, seed) result lives; ``course`` is ``HeightMap.key()``."""

    simulator: str
    course: str
    design: str
    seed: int


class ResultStore(Protocol):
    """What the evaluation and ``select verify`` need of a cache."""

    def get(self, key: CacheKey, trials: int) -> SimulationResult | None: ...

    def put_many(self, items: Iterable[tuple[CacheKey, SimulationResult]]) -> None: ...


class NoCache:
    """A store that keeps nothing (``evaluation.cache=false``)."""

    def get(self, key: CacheKey, trials: int) -> SimulationResult | None:
        return None

    def put_many(self, items: Iterable[tuple[CacheKey, SimulationResult]]) -> None:
        return None


class SimulationCache:
    """The SQLite store (see the module docstring). Counts its hits and misses."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None)
        try:
            self._db.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
            self._db.execute("PRAGMA journal_mode = WAL")
            self._db.execute(_SCHEMA)
            columns = [row[1] for row in self._db.execute("PRAGMA table_info(results)")]
            if columns != list(_COLUMNS):
                raise sqlite3.DatabaseError(f"a table 'results' with other columns {columns}")
        except BaseException:
            self._db.close()
            raise
        self.hits = 0
        self.misses = 0

    def get(self, key: CacheKey, trials: int) -> SimulationResult | None:
        """The first ``trials`` trials of the stored run, or None if fewer are stored."""
        row = self._db.execute(
            "SELECT trials, distances, failures, attempts FROM results "
            "WHERE simulator = ? AND course = ? AND design = ? AND seed = ?",
            (key.simulator, key.course, key.design, key.seed),
        ).fetchone()
        if row is None or row[0] < trials:
            self.misses += 1
            return None
        self.hits += 1
        distances, failures, attempts = (json.loads(column) for column in row[1:])
        return SimulationResult(
            key.design,
            tuple(
                TrialResult(float(d), f, int(a))
                for d, f, a in zip(
                    distances[:trials], failures[:trials], attempts[:trials], strict=True
                )
            ),
        )

    def put(self, key: CacheKey, result: SimulationResult) -> None:
        """Store a run, unless a run at least as long is stored already."""
        self.put_many([(key, result)])

    def put_many(self, items: Iterable[tuple[CacheKey, SimulationResult]]) -> None:
        """Store several runs in one transaction (one commit, one wait for the lock)."""
        rows = [
            (
                key.simulator,
                key.course,
                key.design,
                key.seed,
                len(result.trials),
                json.dumps([t.distance for t in result.trials]),
                json.dumps([t.failure for t in result.trials]),
                json.dumps([t.attempts for t in result.trials]),
            )
            for key, result in items
        ]
        if not rows:
            return
        with self._db:  # one transaction; BEGIN IMMEDIATE takes the write lock up front
            self._db.execute("BEGIN IMMEDIATE")
            self._db.executemany(
                "INSERT INTO results VALUES (?, ?, ?, ?, ?, ?, ?, ?) "
                "ON CONFLICT (simulator, course, design, seed) DO UPDATE SET "
                "trials = excluded.trials, distances = excluded.distances, "
                "failures = excluded.failures, attempts = excluded.attempts "
                "WHERE excluded.trials > results.trials",
                rows,
            )

    def __len__(self) -> int:
        count: int = self._db.execute("SELECT COUNT(*) FROM results").fetchone()[0]
        return count

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> SimulationCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
