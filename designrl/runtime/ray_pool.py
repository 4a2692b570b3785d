"""The Ray layer: the only module that imports ray.

Each actor (one CPU) owns one worker, built in the actor's process by the factory it is
given (for rollouts: one ``RolloutWorker``, so one PyBullet client, for its whole life).
``RayActorPool`` keeps a bounded number of requests in flight per actor, takes results in
completion order with ``ray.wait``, and re-runs a request whose actor died (actors restart
by themselves, ``max_restarts``), so every request comes back exactly once. A request goes
to the least loaded actor, or to a named one (a worker that keeps state for it, such as a
prepared course: a restarted actor has lost that state, so the worker must cope). It knows
nothing of robots: what a request and a result are is the worker's business.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

import ray
import ray._private.ray_constants as ray_constants
from ray.exceptions import ActorUnavailableError, GetTimeoutError, RayActorError

from designrl.config.schema import RayConfig

Request = TypeVar("Request")
Result = TypeVar("Result")
Request_contra = TypeVar("Request_contra", contravariant=True)
Result_co = TypeVar("Result_co", covariant=True)


class Worker(Protocol[Request_contra, Result_co]):
    """What an actor holds: answers one request at a time."""

    def run(self, request: Request_contra) -> Result_co: ...


@dataclass(frozen=True)
class RayRuntime:
    """The runtime this process is attached to."""

    address: str
    cpus: int
    embedded: bool


LOOPBACK_HOSTS = ("127.0.0.1", "localhost")
# How long asking an actor where it runs waits for it to come back from a restart.
RESTART_WAIT_S = 60.0


def _stay_on_loopback() -> None:
    """Keep a runtime on this machine at 127.0.0.1.

    Ray 2.60 replaces 127.0.0.1 by the machine's external IP (and then listens on every
    interface) unless it believes this machine cannot be part of a multi-node cluster, a
    switch it reads once at import. An embedded runtime, or a driver joining one on this
    machine's loopback, needs nobody else to reach it, so flip that switch for this process
    and, through the environment, for the runtime's own processes.
    """
    ray_constants.ENABLE_RAY_CLUSTER = False
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"


def connect(config: RayConfig) -> RayRuntime:
    """Start an embedded runtime, or join a cluster; once per process, then reused."""
    address = config.address or os.environ.get("RAY_ADDRESS") or None
    if not ray.is_initialized():
        common: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": True,
            "logging_level": "ERROR",
        }
        if config.node_ip_address:
            common["_node_ip_address"] = config.node_ip_address
        if address:
            if address.rsplit(":", 1)[0] in LOOPBACK_HOSTS and not config.node_ip_address:
                _stay_on_loopback()
            ray.init(address=address, **common)
        else:
            if config.node_ip_address in (None, *LOOPBACK_HOSTS):
                _stay_on_loopback()
                common["_node_ip_address"] = "127.0.0.1"
            ray.init(num_cpus=config.num_cpus or os.cpu_count() or 1, **common)
    cpus = int(ray.cluster_resources().get("CPU", 1))  # type: ignore[no-untyped-call]
    context = ray.get_runtime_context()
    return RayRuntime(str(context.gcs_address), cpus, embedded=not address)


def local_node_id() -> str:
    """The Ray node this process runs on."""
    return str(ray.get_runtime_context().get_node_id())


def disconnect() -> None:
    """Leave (or, if embedded, stop) the runtime this process attached to."""
    if ray.is_initialized():
        ray.shutdown()


class _Actor:
    """Thin remote wrapper around the plain worker that ``make_worker(index)`` builds."""

    def __init__(self, make_worker: Callable[[int], Worker[Any, Any]], index: int) -> None:
        self.worker = make_worker(index)

    def run(self, request: Any) -> Any:
        return self.worker.run(request)

    def where(self) -> str:
        return f"{ray.get_runtime_context().get_node_id()}:{os.getpid()}"


class RayActorPool(Generic[Request, Result]):
    """Actors with requests in flight and lost ones re-run."""

    def __init__(
        self,
        make_worker: Callable[[int], Worker[Request, Result]],
        num_actors: int,
        in_flight_per_actor: int,
        max_restarts: int = -1,
    ) -> None:
        if num_actors < 1 or in_flight_per_actor < 1:
            raise ValueError("need at least one actor and one request in flight per actor")
        # SPREAD: one actor per node before two on one, so a lost node costs few actors
        # (a restarted actor goes wherever a CPU is free).
        remote = ray.remote(num_cpus=1, max_restarts=max_restarts, scheduling_strategy="SPREAD")(
            _Actor
        )
        # The factory goes by value: a restarted actor must not depend on an object-store copy.
        self._actors: list[Any] = [remote.remote(make_worker, i) for i in range(num_actors)]
        self._limit = in_flight_per_actor
        # ref -> (request, actor index, whether it was for that actor only)
        self._in_flight: dict[Any, tuple[Request, int, bool]] = {}
        self._load = [0] * num_actors
        self._queue: deque[Request] = deque()  # for any actor
        self._queues: list[deque[Request]] = [deque() for _ in range(num_actors)]  # for one
        self._restarts = 0
        # where() calls: ref -> (actor index, whether a new place counts as a restart).
        # One per actor at the start learns its first process without counting; after
        # each failed request one more is answered by the actor's next process. Several
        # failures of one death all answer from the same new place, and a failure that
        # was no death answers from the old one: either way a restart is counted once,
        # or not at all.
        self._probes: dict[Any, tuple[int, bool]] = {
            actor.where.remote(): (index, False) for index, actor in enumerate(self._actors)
        }
        self._places: list[str | None] = [None] * num_actors
        self._resubmitted = 0

    @property
    def num_workers(self) -> int:
        return len(self._actors)

    @property
    def restarts(self) -> int:
        # Idle (a run's end): wait for the last restarted actor to answer; busy: count only
        # the answers already in, so training never waits here.
        restarting = any(counts for _, counts in self._probes.values())
        self._settle_probes(timeout=RESTART_WAIT_S if restarting and not self._in_flight else 0.0)
        return self._restarts

    def _probe(self, index: int, counts: bool = True) -> None:
        self._probes[self._actors[index].where.remote()] = (index, counts)

    def _settle_probes(self, timeout: float) -> None:
        """Count a restart when an actor answers from a process it did not answer from
        before. One death can fail several requests (those in flight, and any sent before
        Ray notices it), and a slow restart widens that window: counting failures counted
        one SIGKILL two or three times."""
        if not self._probes:
            return
        ready, _ = ray.wait(list(self._probes), num_returns=len(self._probes), timeout=timeout)
        # First places before restarts: an actor answers its calls in the order sent.
        for ref in sorted(ready, key=lambda r: self._probes[r][1]):
            index, counts = self._probes.pop(ref)
            try:
                place = str(ray.get(ref))
            except (RayActorError, ActorUnavailableError):
                # Died before answering: its next process answers, and that is a restart.
                self._probe(index)
                continue
            if not counts and self._places[index] is None:
                self._places[index] = place
            elif place != self._places[index]:
                self._places[index] = place
                self._restarts += 1

    @property
    def resubmitted(self) -> int:
        return self._resubmitted

    def submit(self, request: Request, worker: int | None = None) -> None:
        """Queue ``request`` for any actor, or for actor ``worker``."""
        if worker is None:
            self._queue.append(request)
        else:
            if not 0 <= worker < len(self._actors):
                raise ValueError(f"worker={worker}: the pool has {len(self._actors)} actors")
            self._queues[worker].append(request)
        self._dispatch()

    def _send(self, index: int, request: Request, targeted: bool) -> None:
        ref = self._actors[index].run.remote(request)
        self._in_flight[ref] = (request, index, targeted)
        self._load[index] += 1

    def _dispatch(self) -> None:
        # An actor's own requests first (they wait for nobody else), then shared ones to
        # whichever actor is least loaded.
        for index, queue in enumerate(self._queues):
            while queue and self._load[index] < self._limit:
                self._send(index, queue.popleft(), targeted=True)
        while self._queue:
            index = min(range(len(self._actors)), key=self._load.__getitem__)
            if self._load[index] >= self._limit:
                return
            self._send(index, self._queue.popleft(), targeted=False)

    def wait(self, timeout: float) -> list[Result]:
        if not self._in_flight:
            return []
        ready, _ = ray.wait(list(self._in_flight), num_returns=1, timeout=timeout)
        # Take everything else that is already done too, without waiting again.
        if ready:
            more, _ = ray.wait(list(self._in_flight), num_returns=len(self._in_flight), timeout=0)
            ready = list(dict.fromkeys([*ready, *more]))
        results: list[Result] = []
        for ref in ready:
            request, index, targeted = self._in_flight.pop(ref)
            self._load[index] -= 1
            try:
                results.append(ray.get(ref))
            except (RayActorError, ActorUnavailableError):
                # The actor died with this request; Ray restarts it. Run it again.
                self._probe(index)
                self._resubmitted += 1
                # A request for this actor waits for its restart (same index); any other
                # goes to whichever actor is free first.
                (self._queues[index] if targeted else self._queue).appendleft(request)
        self._dispatch()
        self._settle_probes(timeout=0.0)
        return results

    def workers(self, timeout_s: float = RESTART_WAIT_S) -> list[str]:
        """``node:pid`` of every actor, in actor order. An actor being restarted (Ray's
        memory monitor killed its process, say) is asked again until it is back, for up to
        ``timeout_s``: a run is not ended by asking where its actors live, and the whole
        question never takes longer than that (an actor that does not answer raises
        ``GetTimeoutError``)."""
        deadline = time.monotonic() + timeout_s
        places: list[str] = []
        for actor in self._actors:
            while True:
                try:
                    remaining = max(deadline - time.monotonic(), 0.1)
                    places.append(str(ray.get(actor.where.remote(), timeout=remaining)))
                    break
                except (RayActorError, ActorUnavailableError, GetTimeoutError):
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.5)
        return places

    def placements(self) -> list[tuple[str, int]]:
        """(Ray node id, process id) of every actor, in actor order."""
        return [(node, int(pid)) for node, pid in (w.split(":") for w in self.workers())]

    def actor_handles(self) -> list[Any]:
        return list(self._actors)

    def close(self) -> None:
        for actor in self._actors:
            ray.kill(actor, no_restart=True)
        self._actors = []
        self._in_flight = {}
