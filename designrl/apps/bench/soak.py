"""``designrl bench soak``: train for a while on real Ray actors while a random actor is
SIGKILLed at a fixed interval, then account for every episode and for memory.

Each episode the learner starts must enter replay exactly once (its N_max transitions),
whatever happened to the actor that held it; the learner's and every actor's resident
memory is sampled throughout, and its growth from the second minute to the end reported.
"""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from designrl.config.schema import AppConfig
from designrl.errors import UsageError
from designrl.rl.builder import make_trainer
from designrl.rl.rollouts import make_rollout_pool
from designrl.runtime.ray_pool import local_node_id
from designrl.sim.factory import make_design_space

MB = 1024 * 1024


def rss_bytes(pid: int) -> int | None:
    """Resident set size of a process on this machine (None once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class _Chaos(threading.Thread):
    """Every ``interval`` seconds: sample memory; every ``kill_every``: SIGKILL one actor."""

    def __init__(self, pool: Any, kill_every: float, sample_every: float, seed: int) -> None:
        super().__init__(daemon=True, name="soak-chaos")
        self.pool, self.kill_every, self.sample_every = pool, kill_every, sample_every
        self.rng = random.Random(seed)
        self.stop = threading.Event()
        self.kills: list[dict[str, Any]] = []
        self.samples: list[dict[str, Any]] = []
        self.start_time = time.monotonic()

    def _actor_pids(self) -> list[int]:
        """Pids of the actors on this machine: only those can be killed and measured here."""
        here = local_node_id()
        return [pid for node, pid in self.pool.placements() if node == here]

    def run(self) -> None:
        next_kill = self.kill_every
        while not self.stop.wait(self.sample_every):
            elapsed = time.monotonic() - self.start_time
            try:
                pids = self._actor_pids()
            except Exception:  # an actor is restarting: sample again next time
                continue
            self.samples.append(
                {
                    "t": round(elapsed, 1),
                    "learner": rss_bytes(os.getpid()),
                    "actors": [rss_bytes(pid) for pid in pids],
                }
            )
            if elapsed >= next_kill and pids:
                next_kill += self.kill_every
                victim = self.rng.randrange(len(pids))
                try:
                    os.kill(pids[victim], signal.SIGKILL)
                    self.kills.append({"t": round(elapsed, 1), "actor": victim})
                except ProcessLookupError:
                    pass


def _growth(samples: list[dict[str, Any]], after_s: float) -> dict[str, Any]:
    """Memory growth from the first sample at or after ``after_s`` to the last, in MB."""
    later = [s for s in samples if s["t"] >= after_s] or samples[-1:]
    if not later:
        return {"learner_mb": None, "actors_mb": [], "actors_peak_mb": []}
    first, last = later[0], later[-1]
    actors = len(last["actors"])

    def at(sample: dict[str, Any], i: int) -> float | None:
        value = sample["actors"][i] if i < len(sample["actors"]) else None
        return None if value is None else value / MB

    growth, peak = [], []
    for i in range(actors):
        start, end = at(first, i), at(last, i)
        growth.append(None if start is None or end is None else round(end - start, 1))
        seen = [v for v in (at(s, i) for s in later) if v is not None]
        peak.append(round(max(seen), 1) if seen else None)
    learner = (
        round((last["learner"] - first["learner"]) / MB, 1)
        if first["learner"] and last["learner"]
        else None
    )
    return {"learner_mb": learner, "actors_mb": growth, "actors_peak_mb": peak}


def bench_soak(config: AppConfig) -> dict[str, Any]:
    """Train for ``soak.minutes`` while killing a random actor every ``soak.kill_interval_s``."""

    soak = config.soak
    for key in ("minutes", "kill_interval_s", "sample_interval_s"):
        if not getattr(soak, key) > 0:
            raise UsageError(f"soak.{key}={getattr(soak, key)}: must be positive")
    torch.set_num_threads(1)
    # Episodes are bounded by time, not count; no evaluations or checkpoints interfere.
    config = dataclasses.replace(
        config,
        train=dataclasses.replace(
            config.train,
            episodes=10**9,
            eval_terrains=0,
            checkpoint_interval=10**9,
            eval_interval=10**9,
        ),
    )
    space = make_design_space(config)
    pool, _ = make_rollout_pool(config)
    chaos = _Chaos(pool, soak.kill_interval_s, soak.sample_interval_s, config.seed)
    deadline = time.monotonic() + soak.minutes * 60
    try:
        with tempfile.TemporaryDirectory() as folder:
            trainer = make_trainer(
                config, space, pool, Path(folder) / "checkpoint.pt", progress=True
            )
            chaos.start()
            summary = trainer.run(should_stop=lambda: time.monotonic() >= deadline)
            chaos.stop.set()
            chaos.join(timeout=30)
            replay = trainer.replay
            ids, counts = np.unique(replay.episode_id[: replay.count], return_counts=True)
            # Episodes whose design went out; courses still being prepared when time ran
            # out had none chosen yet (the final checkpoint keeps them for a resume).
            started = trainer.next_episode_id
            unchosen = sum(not episode.chosen for episode in trainer.schedule)
            submitted = started - unchosen
            in_replay = len(trainer.completed_ids)
            # Replay keeps every transition of this run unless it overflowed its capacity.
            overflowed = replay.count >= replay.capacity
    finally:
        chaos.stop.set()
        pool.close()
    n_slots = space.n_slots
    # From the second minute (the first holds imports, warm-up and replay's first fill);
    # a run shorter than two minutes measures its second half.
    after_s = min(60.0, soak.minutes * 30.0)
    growth = _growth(chaos.samples, after_s)
    replay_mb = float(replay.nbytes / MB)
    return {
        "minutes": soak.minutes,
        "kill_interval_s": soak.kill_interval_s,
        "episodes_submitted": submitted,
        "episodes_in_replay": in_replay,
        "courses_prepared_not_run": unchosen,
        # Started and neither in replay nor still scheduled: lost.
        "episodes_lost": started - in_replay - len(trainer.schedule),
        "episodes_duplicated": int(np.sum(counts > n_slots)),
        "duplicate_deliveries_dropped": summary.duplicates,
        "replay_transitions_per_episode_ok": bool(overflowed or np.all(counts == n_slots)),
        "replay_distinct_episodes": len(ids),
        "actor_kills": len(chaos.kills),
        "actor_restarts": summary.restarts,
        "evaluations_rerun": summary.resubmitted,
        "evals_per_s": round(summary.evals_per_s, 3),
        "memory_growth_from_s": after_s,
        "memory_growth": growth,
        "replay_mb_at_end": round(replay_mb, 1),
        "memory_samples": len(chaos.samples),
        "bounds": {
            "learner_mb": "replay_mb_at_end + 64 (the replay buffer is the only store that "
            "grows, up to replay.capacity transitions)",
            "actor_mb": 64,
        },
    }
