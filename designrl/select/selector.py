"""A trained Q-network ready for selection, loaded from a checkpoint file or an MLflow run.

The network is rebuilt from the checkpoint's own recorded config (layer sizes, observation
grid, design space), so a checkpoint carries everything selection needs; a mismatch with the
config the user asked for is refused rather than silently used.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from designrl.config.schema import (
    DesignSpaceConfig,
    LoggerConfig,
    ObservationConfig,
    SlotConfig,
)
from designrl.errors import UsageError
from designrl.rl.checkpoint import load_checkpoint
from designrl.rl.network import QNetwork
from designrl.runtime.tracking import download_checkpoint, load_logged_model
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


def _space_from(recorded: dict[str, Any]) -> DesignSpace:
    slots = [SlotConfig(s["name"], list(s["mounts"])) for s in recorded["slots"]]
    config = DesignSpaceConfig(
        recorded["name"],
        list(recorded["modules"]),
        dict(recorded["module_kinds"]),
        recorded["empty_module"],
        slots,
        list(recorded["required"]),
    )
    return DesignSpace.from_config(config)


def _selector(
    config: dict[str, Any], weights: Any, source: str, episodes: int, run_id: str | None
) -> TrainedSelector:
    """Rebuild the network a training config describes and load its weights."""
    try:
        dqn = config["dqn"]
        observation = ObservationConfig(**config["train"]["terrain"]["observation"])
        space = _space_from(config["design_space"])
        network = QNetwork(
            observation.shape,
            space.state_size,
            space.n_modules,
            dqn["conv_channels"],
            dqn["kernel_size"],
            dqn["hidden_sizes"],
            dqn["height_scale"],
        )
        network.load_state_dict(weights)
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise UsageError(f"{source}: not a designrl Q-network ({error})") from None
    network.eval()
    torch.set_flush_denormal(True)  # trained weights produce denormals that stall CPU math
    terrain = config["train"].get("terrain")
    return TrainedSelector(
        network, space, observation, source, episodes, run_id, terrain if terrain else None
    )


def selector_from_checkpoint(path: Path, source: str | None = None) -> TrainedSelector:
    payload = load_checkpoint(path)
    try:
        config = json.loads(payload["config"])
        weights = payload["learner"]["online"] if "learner" in payload else payload["network"]
    except (KeyError, TypeError, ValueError) as error:
        raise UsageError(
            f"checkpoint {path}: not a designrl Q-network checkpoint ({error})"
        ) from None
    episodes = int(payload.get("counters", {}).get("completed", payload.get("episodes", 0)))
    run_id = str(payload.get("run_id") or "") or None
    return _selector(config, weights, source or f"checkpoint {path}", episodes, run_id)


def selector_from_model_uri(uri: str, logger: LoggerConfig) -> TrainedSelector:
    """An MLflow model (``models:/<id>`` or ``models:/<name>/<version>``) logged by
    ``designrl train``; its layer sizes and design space come from the source run's
    ``config.yaml``."""
    logged = load_logged_model(uri, logger)
    return _selector(logged.config, logged.state_dict, f"MLflow model {uri}", 0, logged.run_id)


def load_selector(source: str, logger: LoggerConfig) -> TrainedSelector:
    """From a checkpoint path, an MLflow model URI, or the latest checkpoint of a run id."""
    path = Path(source).expanduser()
    if path.is_file():
        return selector_from_checkpoint(path)
    if source.startswith("models:/"):
        return selector_from_model_uri(source, logger)
    if path.suffix == ".pt" or "/" in source:
        raise UsageError(f"checkpoint={source!r}: no such checkpoint file")
    with tempfile.TemporaryDirectory(prefix="designrl-select-") as folder:
        local = download_checkpoint(logger, source, Path(folder), key="checkpoint")
        return selector_from_checkpoint(local, source=f"MLflow run {source}")


def check_compatible(
    selector: TrainedSelector, space: DesignSpace, observation: ObservationConfig
) -> None:
    """Refuse a checkpoint trained for another design space or observation grid."""
    theirs = [s.name for s in selector.space.slots], list(selector.space.modules)
    mine = [s.name for s in space.slots], list(space.modules)
    if theirs != mine:
        raise UsageError(
            f"checkpoint {selector.source}: trained for design space "
            f"{selector.space.name!r} (slots {theirs[0]}, modules {theirs[1]}), not "
            f"{space.name!r} (slots {mine[0]}, modules {mine[1]})"
        )
    if (
        list(selector.observation.shape),
        list(selector.observation.x_range),
        list(selector.observation.y_range),
    ) != (list(observation.shape), list(observation.x_range), list(observation.y_range)):
        raise UsageError(
            f"checkpoint {selector.source}: trained on a {selector.observation.shape} "
            f"observation grid over x {selector.observation.x_range}, y "
            f"{selector.observation.y_range}; this terrain config asks for {observation.shape} "
            f"over x {observation.x_range}, y {observation.y_range}"
        )
