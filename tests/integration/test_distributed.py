"""The Ray rollout pool against a real embedded Ray runtime (started once per module)."""

from __future__ import annotations

import functools
import os
import signal
import time
from dataclasses import replace

import pytest

from designrl.config.loading import load_config
from designrl.rl.episodes import EpisodeRequest, RolloutWorker, course_seed
from designrl.sim.factory import SimulatorSettings

ray = pytest.importorskip("ray")

QUICK = ["experiment=quick", "sim.control_steps=20", "logger=none"]


@pytest.fixture(scope="module")
def runtime():  # type: ignore[no-untyped-def]
    from designrl.runtime.ray_pool import connect

    info = connect(load_config(["ray.num_cpus=2"]).ray)
    yield info
    ray.shutdown()


def _requests(config, count: int) -> list[EpisodeRequest]:  # type: ignore[no-untyped-def]
    designs = ["lll", "lwl", "www", "wll"]
    return [
        EpisodeRequest(
            i, designs[i % 4], replace(config.train.terrain, seed=course_seed(0, i)), 1, i
        )
        for i in range(count)
    ]


def test_actors_return_every_episode_once_in_completion_order(runtime) -> None:  # type: ignore[no-untyped-def]
    from designrl.runtime.ray_pool import RayActorPool

    config = load_config(QUICK)
    pool = RayActorPool(functools.partial(RolloutWorker, SimulatorSettings.of(config)), 2, 2)
    try:
        for request in _requests(config, 10):
            pool.submit(request)
        results = []
        while len(results) < 10:
            results += pool.wait(timeout=60)
        assert sorted(r.episode_id for r in results) == list(range(10))
        assert len({r.worker for r in results}) == 2  # both actors did work
        assert all(len(r.distances) == 1 and r.sim_seconds > 0 for r in results)
    finally:
        pool.close()


def test_an_evaluation_lost_with_a_killed_actor_is_run_again(runtime) -> None:  # type: ignore[no-untyped-def]
    from designrl.runtime.ray_pool import RayActorPool

    config = load_config(QUICK)
    pool = RayActorPool(functools.partial(RolloutWorker, SimulatorSettings.of(config)), 2, 2)
    try:
        pids = [int(w.split(":")[-1]) for w in pool.workers()]
        for request in _requests(config, 12):
            pool.submit(request)
        time.sleep(0.5)
        os.kill(pids[0], signal.SIGKILL)  # a simulator crash, mid-evaluation
        results = []
        deadline = time.time() + 120
        while len(results) < 12 and time.time() < deadline:
            results += pool.wait(timeout=5)
        ids = sorted(r.episode_id for r in results)
        assert ids == list(range(12))  # nothing lost, nothing twice
        assert pool.restarts >= 1 and pool.resubmitted >= 1
        new_pids = [int(w.split(":")[-1]) for w in pool.workers()]
        assert new_pids[0] != pids[0] and new_pids[1] == pids[1]
    finally:
        pool.close()


def test_asking_where_the_actors_run_waits_for_one_being_restarted(runtime) -> None:  # type: ignore[no-untyped-def]
    """A run asks after its first episode; an actor killed just before (as Ray's memory
    monitor does) once ended a curve run with ActorUnavailableError."""
    from designrl.runtime.ray_pool import RayActorPool

    config = load_config(QUICK)
    pool = RayActorPool(functools.partial(RolloutWorker, SimulatorSettings.of(config)), 2, 2)
    try:
        pids = [pid for _, pid in pool.placements()]
        os.kill(pids[0], signal.SIGKILL)
        again = [pid for _, pid in pool.placements()]
        assert again[0] != pids[0] and again[1] == pids[1]
    finally:
        pool.close()


def test_a_request_for_one_actor_runs_there_and_its_prepared_course_comes_back(runtime) -> None:  # type: ignore[no-untyped-def]
    from designrl.rl.episodes import CoursePreparation, EpisodeKind
    from designrl.runtime.ray_pool import RayActorPool

    config = load_config(QUICK)
    pool = RayActorPool(functools.partial(RolloutWorker, SimulatorSettings.of(config)), 2, 2)
    try:
        requests = _requests(config, 6)
        for k, request in enumerate(requests):
            prepare = CoursePreparation(100 + k, replace(config.train.terrain, seed=k))
            pool.submit(replace(request, prepare=prepare), worker=k % 2)
        with pytest.raises(ValueError, match="has 2 actors"):
            pool.submit(requests[0], worker=2)
        results = []
        while len(results) < 6:
            results += pool.wait(timeout=60)
        names = {r.worker_index: r.worker for r in results}
        for r in results:
            assert r.worker_index == r.episode_id % 2 and r.worker == names[r.worker_index]
            assert r.prepared_id == 100 + r.episode_id and r.kind is EpisodeKind.TRAIN
            assert r.prepared_grid is not None
            assert list(r.prepared_grid.shape) == list(config.train.terrain.observation.shape)
    finally:
        pool.close()


def test_ranking_on_the_pool_gives_the_in_process_answer(runtime) -> None:  # type: ignore[no-untyped-def]
    from designrl.evaluate.pooled_ranking import rank_on_pool
    from designrl.rl.rollouts import make_rollout_pool
    from designrl.sim.exhaustive import rank_by_simulation
    from designrl.sim.factory import make_design_space, make_simulator
    from designrl.sim.terrain import generate_height_map

    config = load_config([*QUICK, "terrain=mid", "trials=2"])
    space = make_design_space(config)
    designs = space.valid_designs()
    with make_simulator(config, space) as simulator:
        local = rank_by_simulation(
            simulator, designs, generate_height_map(config.terrain), 2, seed=5
        )
    pool, _ = make_rollout_pool(config, 2)
    try:
        pooled = rank_on_pool(pool, [str(d) for d in designs], config.terrain, 2, seed=5)
    finally:
        pool.close()
    assert [(r.design, r.distances) for r in pooled] == [(r.design, r.distances) for r in local]


class _SlowWorker:
    """Answers each request after ``seconds``: an actor busy with a long simulation."""

    def __init__(self, seconds: float, index: int = 0) -> None:
        self.seconds = seconds

    def run(self, request: int) -> int:
        time.sleep(self.seconds)
        return request


def test_asking_where_the_actors_are_is_bounded_while_they_are_busy(runtime) -> None:  # type: ignore[no-untyped-def]
    from ray.exceptions import GetTimeoutError

    from designrl.runtime.ray_pool import RayActorPool

    pool = RayActorPool(functools.partial(_SlowWorker, 20.0), 1, 1)
    try:
        assert pool.workers(timeout_s=60)  # idle: it answers
        pool.submit(1)
        time.sleep(0.5)  # the actor is now inside run(), and answers only after it
        started = time.monotonic()
        with pytest.raises(GetTimeoutError):
            pool.workers(timeout_s=2.0)
        assert time.monotonic() - started < 6.0
    finally:
        pool.close()
