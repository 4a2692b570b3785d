"""A trained Q-network ready for selection, loaded from a checkpoint file or an MLflow run.

The network is rebuilt from the checkpoint's own recorded config (layer sizes, observation
grid, design space), so a checkpoint carries everything selection needs; a mismatch with the
config the user asked for is refused rather than silently used.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from designrl.config.schema import (
    ControllerConfig,
    DesignSpaceConfig,
    LoggerConfig,
    ObservationConfig,
    SlotConfig,
)
from designrl.errors import UsageError, first_line
from designrl.rl.checkpoint import (
    check_value,
    check_weights,
    entry,
    int_list,
    load_checkpoint,
    trained_weights_key,
)
from designrl.rl.network import QNetwork
from designrl.rl.resume_checks import recorded_controller_identity
from designrl.rl.uncertainty import UncertaintyModel
from designrl.runtime.tracking import download_checkpoint, load_logged_model
from designrl.sim.controllers import controller_identity, identity_mismatch
from designrl.sim.design import DesignSpace


@dataclass(frozen=True)
class TrainedSelector:
    """A network with the design space and observation grid it was trained for."""

    network: QNetwork
    space: DesignSpace
    observation: ObservationConfig
    source: str
    episodes: int
    run_id: str | None = None  # the MLflow training run the network came from, if known
    # The training distribution of courses as recorded (max_block_height, ...), if known.
    training_terrain: dict[str, Any] | None = None
    # How far an estimate may be off (None: a checkpoint without a calibrated model).
    uncertainty: UncertaintyModel | None = None
    # The controller whose distances it learned (``designrl.sim.controllers``).
    controller: dict[str, Any] = field(default_factory=lambda: {"name": "scripted"})

    def std(self, spread: float, step: float) -> float | None:
        """The standard deviation (m) of an estimate whose heads spread by ``spread``, on a
        course whose tallest step is ``step`` (``designrl.rl.uncertainty.course_step``)."""
        return self.uncertainty.std(spread, step) if self.uncertainty is not None else None


def _space_from(recorded: Any, source: str = "checkpoint") -> DesignSpace:
    """The design space a training config recorded (its ``design_space`` section)."""
    at = "design_space"
    if not isinstance(recorded, dict):
        raise UsageError(f"{source}: not a usable designrl checkpoint: {at!r} is not a mapping")
    slots = []
    for index, slot in enumerate(entry(recorded, "slots", list, source, at)):
        where = f"{at}.slots[{index}]"
        mounts = entry(slot, "mounts", list, source, where)
        if not all(isinstance(m, str) for m in mounts):
            raise UsageError(f"{source}: not a usable designrl checkpoint: {where}.mounts {mounts}")
        slots.append(SlotConfig(entry(slot, "name", str, source, where), list(mounts)))
    kinds = entry(recorded, "module_kinds", dict, source, at)
    modules = entry(recorded, "modules", list, source, at)
    required = entry(recorded, "required", list, source, at)
    texts = [*modules, *required, *kinds.keys(), *kinds.values()]
    if not all(isinstance(t, str) for t in texts):
        raise UsageError(
            f"{source}: not a usable designrl checkpoint: 'design_space' holds non-text names"
        )
    space_config = DesignSpaceConfig(
        entry(recorded, "name", str, source, at),
        list(modules),
        dict(kinds),
        entry(recorded, "empty_module", str, source, at),
        slots,
        list(required),
    )
    try:
        return DesignSpace.from_config(space_config)
    except ValueError as error:
        raise UsageError(f"{source}: not a usable designrl checkpoint: {error}") from None


def _observation_from(config: dict[str, Any], source: str) -> ObservationConfig:
    key = "train.terrain.observation"
    shape = int_list(config, f"{key}.shape", source, length=2)
    ranges = []
    for name in ("x_range", "y_range"):
        values = entry(config, f"{key}.{name}", list, source)
        numbers = [
            check_value(v, float, f"{key}.{name}[{i}]", source) for i, v in enumerate(values)
        ]
        if len(numbers) != 2 or not numbers[0] < numbers[1]:
            raise UsageError(
                f"{source}: not a usable designrl checkpoint: {key}.{name}={values} is not "
                "[low, high] with low < high"
            )
        ranges.append(numbers)
    if min(shape) < 1:
        raise UsageError(f"{source}: not a usable designrl checkpoint: {key}.shape={shape}")
    return ObservationConfig(shape=shape, x_range=ranges[0], y_range=ranges[1])


def _check_estimates_are_finite(network: QNetwork, space: DesignSpace, source: str) -> None:
    """Finite weights can still overflow (weights of 1e30 give Q-values of inf): probe the
    network on flat and on tall ground, at every decision, and refuse it if any Q-value is
    not a finite number, rather than rank designs by NaN."""
    grids = torch.stack(
        [torch.zeros(network.grid_shape), torch.full(network.grid_shape, 0.15)]
    ).float()
    states = torch.as_tensor(np.stack([space.encode([0] * step) for step in range(space.n_slots)]))
    with torch.no_grad():
        features = network.terrain_features(grids)
        q = torch.cat(
            [
                network.q_from_features(features[i : i + 1].expand(len(states), -1), states)
                for i in range(len(grids))
            ]
        )
    if not bool(torch.isfinite(q).all()):
        raise UsageError(
            f"{source}: not a usable designrl Q-network: its estimates are not finite numbers "
            "(its weights overflow)"
        )


def _selector(
    config: Any,
    weights: Any,
    source: str,
    episodes: int,
    run_id: str | None,
    weights_key: str = "weights",
    uncertainty: UncertaintyModel | None = None,
) -> TrainedSelector:
    """Rebuild the network a training config describes and load its weights.

    The network is first built on PyTorch's meta device (shapes, no memory), so recorded
    layer sizes that do not match the weights are refused before anything is allocated."""
    if not isinstance(config, dict):
        raise UsageError(f"{source}: not a usable designrl checkpoint: its config is not a mapping")
    observation = _observation_from(config, source)
    space = _space_from(entry(config, "design_space", dict, source), source)
    sizes = (
        observation.shape,
        space.state_size,
        space.n_modules,
        int_list(config, "dqn.conv_channels", source),
        entry(config, "dqn.kernel_size", int, source),
        int_list(config, "dqn.hidden_sizes", source),
        entry(config, "dqn.height_scale", float, source),
        _heads(config, source),
        _global_pool(config, source),
    )
    try:
        with torch.device("meta"):
            layout = QNetwork(*sizes)
    except (ValueError, RuntimeError, TypeError) as error:
        raise UsageError(
            f"{source}: not a designrl Q-network (its recorded layer sizes do not build one: "
            f"{first_line(error)})"
        ) from None
    check_weights(weights, layout.state_dict(), weights_key, source)
    network = QNetwork(*sizes)
    network.load_state_dict(weights)
    network.eval()
    torch.set_flush_denormal(True)  # trained weights produce denormals that stall CPU math
    _check_estimates_are_finite(network, space, source)
    terrain = config["train"].get("terrain")
    return TrainedSelector(
        network,
        space,
        observation,
        source,
        episodes,
        run_id,
        terrain if isinstance(terrain, dict) and terrain else None,
        uncertainty,
        recorded_controller_identity(config, source),
    )


def _heads(config: dict[str, Any], source: str) -> int:
    """``dqn.heads`` as recorded; checkpoints from before the ensemble have one head."""
    dqn = config.get("dqn")
    heads = dqn.get("heads", 1) if isinstance(dqn, dict) else 1
    if not isinstance(heads, int) or isinstance(heads, bool) or not 1 <= heads <= 64:
        raise UsageError(
            f"{source}: not a usable designrl checkpoint: dqn.heads={heads!r} (1 to 64 needed)"
        )
    return heads


def _global_pool(config: dict[str, Any], source: str) -> bool:
    """``dqn.global_pool`` as recorded; checkpoints from before it have none."""
    dqn = config.get("dqn")
    pooled = dqn.get("global_pool", False) if isinstance(dqn, dict) else False
    if not isinstance(pooled, bool):
        raise UsageError(
            f"{source}: not a usable designrl checkpoint: dqn.global_pool={pooled!r} "
            "(true or false needed)"
        )
    return pooled


def selector_from_checkpoint(path: Path, source: str | None = None) -> TrainedSelector:
    """A selector from a checkpoint file: a training checkpoint (its trained network: the
    weight average, else the online one) or a network-only one (the reference network);
    every field it uses is checked first."""
    return selector_from_payload(load_checkpoint(path), source or f"checkpoint {path}")


def selector_from_payload(payload: dict[str, Any], source: str) -> TrainedSelector:
    """A selector from a checkpoint already read (``load_checkpoint``), for a command that
    also rewrites the payload; ``source`` names it in messages."""
    text = entry(payload, "config", str, source)
    try:
        config = json.loads(text)
    except (ValueError, RecursionError) as error:
        raise UsageError(
            f"{source}: not a usable designrl checkpoint: 'config' is not JSON "
            f"({first_line(error)})"
        ) from None
    weights_key = trained_weights_key(payload)
    weights = entry(payload, weights_key, dict, source)
    if "learner" in payload:
        episodes = entry(payload, "counters.completed", int, source)
    else:
        episodes = entry(payload, "episodes", int, source) if "episodes" in payload else 0
    run_id = payload.get("run_id")
    if run_id is not None and not isinstance(run_id, str):
        raise UsageError(f"{source}: not a usable designrl checkpoint: 'run_id' is not text")
    uncertainty = (
        UncertaintyModel.from_json(payload["uncertainty"], source)
        if "uncertainty" in payload
        else None
    )
    return _selector(
        config, weights, source, max(episodes, 0), run_id or None, weights_key, uncertainty
    )


def selector_from_model_uri(uri: str, logger: LoggerConfig) -> TrainedSelector:
    """An MLflow model (``models:/<id>`` or ``models:/<name>/<version>``) logged by
    ``designrl train``; its layer sizes and design space come from the source run's
    ``config.yaml``."""
    logged = load_logged_model(uri, logger)
    return _selector(logged.config, logged.state_dict, f"MLflow model {uri}", 0, logged.run_id)


def load_selector(source: str, logger: LoggerConfig) -> TrainedSelector:
    """From a checkpoint path, an MLflow model URI, or the latest checkpoint of a run id.

    Anything at the path (a directory, a FIFO, a device, a symlink) is taken as a checkpoint
    path and refused by ``load_checkpoint``'s file rules; it never opens a tracking store."""
    path = Path(source).expanduser()
    if source.startswith("models:/"):
        return selector_from_model_uri(source, logger)
    if os.path.lexists(path):
        return selector_from_checkpoint(path)
    if path.suffix == ".pt" or "/" in source:
        raise UsageError(f"checkpoint={source!r}: no such checkpoint file")
    with tempfile.TemporaryDirectory(prefix="designrl-select-") as folder:
        local = download_checkpoint(logger, source, Path(folder), key="checkpoint")
        return selector_from_checkpoint(local, source=f"MLflow run {source}")


def check_compatible(
    selector: TrainedSelector,
    space: DesignSpace,
    observation: ObservationConfig,
    controller: ControllerConfig,
) -> None:
    """Refuse a checkpoint trained for another design space or observation grid, or on
    another controller's distances (its estimates would answer for a robot that is not
    the one this config simulates)."""
    mismatch = identity_mismatch(selector.controller, controller_identity(controller))
    if mismatch is not None:
        raise UsageError(
            f"{selector.source}: {mismatch} (its estimates are of that controller's "
            "distances: select with the one it was trained with)"
        )
    theirs = [s.name for s in selector.space.slots], list(selector.space.modules)
    mine = [s.name for s in space.slots], list(space.modules)
    # The same letters for other modules (or other mounts) are another space too.
    same_modules = selector.space.module_kinds == space.module_kinds and [
        s.mounts for s in selector.space.slots
    ] == [s.mounts for s in space.slots]
    if theirs != mine:
        raise UsageError(
            f"{selector.source}: trained for design space "
            f"{selector.space.name!r} (slots {theirs[0]}, modules {theirs[1]}), not "
            f"{space.name!r} (slots {mine[0]}, modules {mine[1]})"
        )
    if not same_modules:
        raise UsageError(
            f"{selector.source}: trained for design space {selector.space.name!r} with "
            f"modules {selector.space.module_kinds} on mounts "
            f"{[list(s.mounts) for s in selector.space.slots]}; {space.name!r} has "
            f"{space.module_kinds} on {[list(s.mounts) for s in space.slots]}"
        )
    if (
        list(selector.observation.shape),
        list(selector.observation.x_range),
        list(selector.observation.y_range),
    ) != (list(observation.shape), list(observation.x_range), list(observation.y_range)):
        raise UsageError(
            f"{selector.source}: trained on a {selector.observation.shape} "
            f"observation grid over x {selector.observation.x_range}, y "
            f"{selector.observation.y_range}; this terrain config asks for {observation.shape} "
            f"over x {observation.x_range}, y {observation.y_range}"
        )
