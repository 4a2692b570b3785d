"""``designrl bench replay``: the prioritized replay at a capacity of 10^6 transitions against
TorchRL's prioritized replay buffer at the same capacity, alpha, beta and batch.

Both buffers are filled with the same transitions (three per episode, the episode's terrain
grid on each), given the same random priorities, then a batch of 256 is sampled and its
priorities updated with new TD errors a few hundred times, each call timed on its own.
TorchRL's is ``TensorDictPrioritizedReplayBuffer`` on ``LazyTensorStorage``, the library's
own choice for tensors, with its default float32 segment trees in C++. Memory is each
buffer's resident growth while it is built and filled (read from /proc), beside the bytes
it holds. TorchRL is a development dependency: without it, or without its compiled segment
trees, its part says why it did not run.
"""

from __future__ import annotations

import gc
import importlib
import statistics
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from designrl.config.schema import AppConfig
from designrl.errors import first_line
from designrl.rl.replay import PrioritizedReplay, Transition
from designrl.sim.factory import make_design_space

CAPACITY = 10**6
BATCH = 256
REPEATS = 300
TARGETS = {"sample_ms": 1.0, "update_ms": 1.0}
TRANSITIONS_PER_EPISODE = 3
EPISODES_PER_ADD = 1000  # the fill adds (and TorchRL extends) 3000 transitions per call
DISTINCT_GRIDS = 256  # terrain grids cycled over the episodes
MB = 1024 * 1024


class Workload(NamedTuple):
    """What both buffers are given: the fill, the initial TD errors, each batch's errors."""

    grids: np.ndarray  # (DISTINCT_GRIDS, H, W)
    state_size: int
    capacity: int
    td_errors: np.ndarray  # (capacity,)
    batch_errors: np.ndarray  # (repeats, batch)
    alpha: float
    beta: float
    epsilon: float
    seed: int


class Chunk(NamedTuple):
    """The transitions of ``EPISODES_PER_ADD`` episodes as row arrays."""

    episode: np.ndarray  # the episode id of each row
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_state: np.ndarray
    done: np.ndarray


def _chunks(work: Workload) -> Iterator[Chunk]:
    rng = np.random.default_rng(work.seed)
    episodes = -(-work.capacity // TRANSITIONS_PER_EPISODE)
    for first in range(0, episodes, EPISODES_PER_ADD):
        ids = np.arange(first, min(first + EPISODES_PER_ADD, episodes))
        episode = np.repeat(ids, TRANSITIONS_PER_EPISODE)
        step = np.tile(np.arange(TRANSITIONS_PER_EPISODE), len(ids))
        n = len(episode)
        yield Chunk(
            episode,
            (rng.random((n, work.state_size)) < 0.3).astype(np.float32),
            rng.integers(0, 3, n),
            np.where(step == TRANSITIONS_PER_EPISODE - 1, rng.uniform(0, 10, n), 0.0),
            (rng.random((n, work.state_size)) < 0.3).astype(np.float32),
            step == TRANSITIONS_PER_EPISODE - 1,
        )


def resident_bytes() -> int | None:
    """This process's resident memory (None where /proc is not there)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * 4096
    except (OSError, IndexError, ValueError):
        return None


def _mb(value: float | None) -> float | None:
    return None if value is None else round(value / MB, 1)


def _grown(before: int | None) -> float | None:
    after = resident_bytes()
    return None if before is None or after is None else _mb(after - before)


def _time_calls(
    work: Workload, sample: Callable[[int], Any], update: Callable[[Any, int], None]
) -> dict[str, float]:
    """Median and p90 of ``sample(batch)`` and of ``update(batch, r)``, each call timed."""
    sampled, updated = [], []
    for r in range(len(work.batch_errors)):
        start = time.perf_counter()
        batch = sample(work.batch_errors.shape[1])
        middle = time.perf_counter()
        update(batch, r)
        sampled.append(middle - start)
        updated.append(time.perf_counter() - middle)
    return {
        "sample_ms_median": round(statistics.median(sampled) * 1000, 3),
        "sample_ms_p90": round(float(np.percentile(sampled, 90)) * 1000, 3),
        "update_ms_median": round(statistics.median(updated) * 1000, 3),
        "update_ms_p90": round(float(np.percentile(updated, 90)) * 1000, 3),
    }


def _bench_designrl(work: Workload) -> dict[str, Any]:
    before = resident_bytes()
    grid_shape = (work.grids.shape[1], work.grids.shape[2])
    replay = PrioritizedReplay(
        work.capacity, grid_shape, work.state_size, work.alpha, work.epsilon, work.seed
    )
    fill_s = 0.0
    for chunk in _chunks(work):
        transitions = []
        for k in range(0, len(chunk.episode), TRANSITIONS_PER_EPISODE):
            grid = work.grids[chunk.episode[k] % DISTINCT_GRIDS]  # one array per episode
            transitions += [
                Transition(
                    grid,
                    chunk.state[i],
                    int(chunk.action[i]),
                    float(chunk.reward[i]),
                    chunk.next_state[i],
                    bool(chunk.done[i]),
                    int(chunk.episode[i]),
                )
                for i in range(k, k + TRANSITIONS_PER_EPISODE)
            ]
        start = time.perf_counter()
        replay.add(transitions)
        fill_s += time.perf_counter() - start
    replay.update_priorities(np.arange(work.capacity), work.td_errors)
    resident_mb = _grown(before)
    timings = _time_calls(
        work,
        lambda n: replay.sample(n, work.beta),
        lambda batch, r: replay.update_priorities(batch.indices, work.batch_errors[r]),
    )
    grid_bytes = work.grids[0].nbytes
    return {
        "implementation": "designrl.rl.replay.PrioritizedReplay",
        "fill_s": round(fill_s, 2),
        **timings,
        "resident_mb": resident_mb,
        "held_mb": _mb(replay.nbytes),
        "terrain_grids_stored": replay.slots_touched,
        "terrain_mb": _mb(replay.slots_touched * grid_bytes),
        "terrain_mb_one_per_transition": _mb(work.capacity * grid_bytes),
    }


def _torchrl_segment_trees() -> tuple[Any, str]:
    """TorchRL's compiled segment trees and where they come from; raises ``ImportError``
    (with the loader's reason) when the installed torchrl cannot load them."""
    trees = importlib.import_module("torchrl._torchrl")
    if not hasattr(trees, "SumSegmentTreeFp32"):
        raise ImportError(f"{trees.__name__} has no SumSegmentTreeFp32")
    return trees, str(getattr(trees, "__file__", "built in"))


def _bench_torchrl(work: Workload) -> dict[str, Any]:
    try:
        torchrl = importlib.import_module("torchrl")
        tensordict = importlib.import_module("tensordict")
    except ImportError as error:
        return {"available": False, "reason": f"not installed ({first_line(error)})"}
    try:
        _, trees_from = _torchrl_segment_trees()
    except ImportError as error:
        # A wheel built against another torch fails on a C++ symbol: say which versions.
        return {
            "available": False,
            "reason": f"torchrl {torchrl.__version__}'s compiled segment trees do not load "
            f"with torch {torch.__version__}: {first_line(error)[:200]}",
        }
    from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer

    before = resident_bytes()
    buffer = TensorDictPrioritizedReplayBuffer(
        alpha=work.alpha,
        beta=work.beta,
        eps=work.epsilon,
        storage=LazyTensorStorage(work.capacity),
        generator=torch.Generator().manual_seed(work.seed),
    )
    grids = torch.from_numpy(work.grids)
    fill_s, row_bytes = 0.0, 0.0
    for chunk in _chunks(work):
        rows = tensordict.TensorDict(
            {
                "terrain": grids[torch.from_numpy(chunk.episode % DISTINCT_GRIDS)],
                "state": torch.from_numpy(chunk.state),
                "action": torch.from_numpy(chunk.action),
                "reward": torch.from_numpy(chunk.reward.astype(np.float32)),
                "next_state": torch.from_numpy(chunk.next_state),
                "done": torch.from_numpy(chunk.done),
                "episode_id": torch.from_numpy(chunk.episode),
            },
            batch_size=[len(chunk.episode)],
        )
        row_bytes = rows.bytes() / len(chunk.episode)
        start = time.perf_counter()
        buffer.extend(rows)
        fill_s += time.perf_counter() - start
    # TorchRL adds eps and raises to alpha itself, as ours does: pass |TD error|.
    buffer.update_priority(
        torch.arange(work.capacity), torch.from_numpy(np.abs(work.td_errors).astype(np.float32))
    )
    resident_mb = _grown(before)
    errors = torch.from_numpy(np.abs(work.batch_errors).astype(np.float32))
    timings = _time_calls(
        work,
        lambda n: buffer.sample(n),
        lambda batch, r: buffer.update_priority(batch["index"], errors[r]),
    )
    # Two float32 trees (sum and min) over the next power of two above the capacity.
    tree_bytes = 2 * 2 * (1 << work.capacity.bit_length()) * 4
    return {
        "available": True,
        "implementation": "torchrl.data.TensorDictPrioritizedReplayBuffer(LazyTensorStorage)",
        "torchrl_version": torchrl.__version__,
        "tensordict_version": tensordict.__version__,
        "segment_trees": trees_from,
        "fill_s": round(fill_s, 2),
        **timings,
        "resident_mb": resident_mb,
        "held_mb": _mb(row_bytes * work.capacity + tree_bytes),
    }


def bench_replay(
    config: AppConfig, capacity: int = CAPACITY, batch: int = BATCH, repeats: int = REPEATS
) -> dict[str, Any]:
    """Fill time, sample and update latency and memory of a full 10^6-transition buffer,
    ours then TorchRL's, with the configured alpha, epsilon and (initial) beta, on one core."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(config.seed)
    space = make_design_space(config)
    shape = config.train.terrain.observation.shape
    grids = rng.uniform(0.0, 0.15, (DISTINCT_GRIDS, shape[0], shape[1])).astype(np.float32)
    work = Workload(
        grids,
        space.state_size,
        capacity,
        rng.standard_normal(capacity) * 2.0,
        rng.standard_normal((repeats, batch)) * 2.0,
        config.replay.alpha,
        config.replay.beta_start,
        config.replay.epsilon,
        config.seed,
    )
    ours = _bench_designrl(work)
    gc.collect()  # the first buffer is gone before the second is measured
    theirs = _bench_torchrl(work)
    return {
        "capacity": capacity,
        "batch": batch,
        "repeats": repeats,
        "alpha": work.alpha,
        "beta": work.beta,
        "epsilon": work.epsilon,
        "grid": [shape[0], shape[1]],
        "transitions_per_episode": TRANSITIONS_PER_EPISODE,
        "designrl": ours,
        "torchrl": theirs,
        "targets": TARGETS,
    }
