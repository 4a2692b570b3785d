"""What a training checkpoint must hold before a run resumes from it, beyond the shapes and
types ``checkpoint.check_like`` compares with a template: the same design space and grid,
and counts and indices that agree with each other. Each broken rule is one ``UsageError``
line naming the key."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

from designrl.config.schema import ObservationConfig
from designrl.errors import UsageError
from designrl.rl.checkpoint import entry, int_list, to_safe
from designrl.sim.controllers import identity_from_record, identity_mismatch
from designrl.sim.design import DesignSpace

# Where a run's recorded config names its controller (``designrl.rl.builder``).
CONTROLLER_IDENTITY = "controller_identity"
# And the simulator revision its rewards came from (``designrl.sim.cache``).
SIMULATION_REVISION_KEY = "simulation_revision"


def check_design_space(state: Mapping[str, Any], space: DesignSpace, source: str) -> None:
    """The checkpoint was trained for this design space (its slots and modules)."""
    name = entry(state, "design_space.name", str, source)
    slots = entry(state, "design_space.slots", list, source)
    modules = entry(state, "design_space.modules", list, source)
    mine = [s.name for s in space.slots], list(space.modules)
    if (slots, modules) != mine:
        raise UsageError(
            f"{source}: design space {name!r} (slots {slots}, modules {modules}) does not "
            f"match this config's {space.name!r} (slots {mine[0]}, modules {mine[1]})"
        )


def check_compatible(
    state: Mapping[str, Any], space: DesignSpace, observation: ObservationConfig, source: str
) -> None:
    """The checkpoint's design space and observation grid are the ones this run uses."""
    check_design_space(state, space, source)
    theirs = entry(state, "observation", dict, source)
    grid = to_safe(dataclasses.asdict(observation))  # tuples: lists
    if theirs != grid:
        raise UsageError(
            f"{source}: trained on the observation grid {theirs}; this config's "
            f"train.terrain.observation is {grid}"
        )


def recorded_controller_identity(recorded: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The controller identity a run recorded with its config; a run from before
    identities were recorded has only its controller section (all such runs drove with
    the scripted gait)."""
    identity = recorded.get(CONTROLLER_IDENTITY)
    if identity is None:
        identity = identity_from_record(entry(recorded, "controller", dict, source))
    if not isinstance(identity, dict):
        raise UsageError(
            f"{source}: not a usable designrl checkpoint: its controller identity is not a mapping"
        )
    return identity


def check_controller(state: Mapping[str, Any], mine: Mapping[str, Any] | None, source: str) -> None:
    """The checkpoint's rewards came from this run's controller (``mine``: its identity, as
    the run records it; ``None``: a run that records none, checked by nothing)."""
    if mine is None:
        return
    try:
        recorded = json.loads(entry(state, "config", str, source))
    except (ValueError, RecursionError):
        raise UsageError(f"{source}: 'config' is not JSON") from None
    if not isinstance(recorded, dict):
        raise UsageError(f"{source}: 'config' is not a mapping")
    mismatch = identity_mismatch(recorded_controller_identity(recorded, source), mine)
    if mismatch is not None:
        raise UsageError(f"{source}: {mismatch} (a resumed run keeps its controller)")


def check_progress(
    state: Mapping[str, Any], space: DesignSpace, capacity: int, source: str
) -> None:
    """What ``check_like`` cannot see: counts that agree, indices in range."""

    def refuse(key: str, problem: str) -> UsageError:
        return UsageError(f"{source}: not a usable designrl checkpoint: {key!r} {problem}")

    replay = state["replay"]
    count = int(replay["count"])
    if not 0 <= count <= capacity:
        raise refuse("replay.count", f"is {count}; this replay holds 0 to {capacity}")
    for key in (
        "state",
        "next_state",
        "action",
        "reward",
        "done",
        "episode_id",
        "terrain_index",
        "priorities",
    ):
        if len(replay[key]) != count:
            raise refuse(f"replay.{key}", f"has {len(replay[key])} rows, replay.count is {count}")
    terrains = len(replay["terrain_unique"])
    if count and not bool(
        ((replay["terrain_index"] >= 0) & (replay["terrain_index"] < terrains)).all()
    ):
        raise refuse("replay.terrain_index", f"points outside the {terrains} stored terrains")
    if count and not bool(((replay["action"] >= 0) & (replay["action"] < space.n_modules)).all()):
        raise refuse("replay.action", f"holds actions outside 0..{space.n_modules - 1}")
    if count and not bool((replay["priorities"] > 0).all()):
        raise refuse("replay.priorities", "holds priorities that are not positive")
    if not float(replay["max_priority"]) > 0:
        raise refuse("replay.max_priority", "is not positive")
    if not 0 <= int(replay["cursor"]) < capacity:
        raise refuse("replay.cursor", f"is outside 0..{capacity - 1}")
    counters = state["counters"]
    for key, value in counters.items():
        if isinstance(value, int) and value < 0:
            raise refuse(f"counters.{key}", f"is {value}, expected at least 0")
    if int(counters["completed"]) > int(counters["next_episode_id"]):
        raise refuse("counters.completed", "is more than the episodes ever started")
    if len(state["completed_ids"]) != int(counters["completed"]):
        raise refuse(
            "completed_ids", f"has {len(state['completed_ids'])} ids, not counters.completed"
        )
    for index, pending in enumerate(state["pending"]):
        at = f"pending[{index}]"
        episode_id = entry(pending, "episode_id", int, source, at)
        # No actions: a course that was being prepared, its design not chosen yet.
        actions = int_list(pending, "actions", source, None, at)
        if len(actions) not in (0, space.n_slots):
            expected = f"expected 0 or {space.n_slots}"
            raise refuse(f"{at}.actions", f"has {len(actions)} entries, {expected}")
        if not 0 <= episode_id < int(counters["next_episode_id"]):
            raise refuse(f"{at}.episode_id", f"is {episode_id}, never started")
        if not all(0 <= a < space.n_modules for a in actions):
            raise refuse(f"{at}.actions", f"holds actions outside 0..{space.n_modules - 1}")
    run_id = state.get("run_id")
    if run_id is not None and not isinstance(run_id, str):
        raise refuse("run_id", f"is {type(run_id).__name__}, expected text")
    for index, row in enumerate(
        entry(state, "unlogged_metrics", list, source) if "unlogged_metrics" in state else []
    ):
        if not (
            isinstance(row, list | tuple)
            and len(row) == 4
            and isinstance(row[0], str)
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in row[1:])
        ):
            raise refuse(f"unlogged_metrics[{index}]", "is not [key, value, timestamp, step]")
