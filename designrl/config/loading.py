"""Composing ``conf/`` with a command's overrides into the typed ``AppConfig``.

The only place that composes Hydra configs: the command line, the sweep planner and the
evaluation's per-class presets all come through here, so every one of them validates keys,
types and option values the same way, before any simulator, Ray or MLflow starts.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.errors import HydraException, MissingConfigException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from designrl.config.schema import AppConfig
from designrl.config.store import register_configs
from designrl.config.validation import validate
from designrl.errors import UsageError

# The YAML ships inside the package (a non-editable install carries it); DESIGNRL_CONF
# points at another folder of the same shape.
PACKAGE_CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
CONF_DIR = Path(os.environ.get("DESIGNRL_CONF", PACKAGE_CONF_DIR))
NESTED_TOO_DEEPLY = "a value is nested too deeply (brackets or interpolations)"
GROUPS = (
    "design_space",
    "robot",
    "terrain",
    "sim",
    "controller",
    "dqn",
    "replay",
    "train",
    "ray",
    "logger",
    "evaluation",
    "experiment",
    "hparams_search",
)


def group_options(group: str) -> list[str]:
    """The presets of a config group: the YAML files in ``conf/<group>/``."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def one_line(error: BaseException) -> str:
    """Hydra and OmegaConf errors span several lines; keep the lines that name the problem."""
    message = str(error)
    if error.__cause__ is not None and str(error.__cause__) not in message:
        message += "\n" + str(error.__cause__)
    keep: list[str] = []
    for line in message.splitlines():
        line = line.strip()
        if not line or line.startswith(("object_type", "reference_type", "To append", "    ")):
            continue
        if line not in keep:
            keep.append(line)
    return "; ".join(keep)


def _check_overrides(overrides: Sequence[str]) -> None:
    for override in overrides:
        if "=" not in override:
            raise UsageError(f"argument {override!r} is not a key=value override")


def _unknown_preset(error: MissingConfigException) -> UsageError:
    text = str(error)
    for group in GROUPS:
        if f"'{group}/" in text:
            bad = text.split(f"'{group}/", 1)[1].split("'", 1)[0]
            allowed = ", ".join(group_options(group))
            return UsageError(f"unknown {group} preset {bad!r} (allowed: {allowed})")
    return UsageError(one_line(error))


def _bad_value(error: BaseException) -> UsageError:
    """``key='value': allowed: a, b`` for an option outside its Enum, else the error's gist."""
    cause = error if isinstance(error, OmegaConfBaseException) else error.__cause__
    key = getattr(cause, "full_key", None)
    message = str(getattr(cause, "msg", ""))
    if key and "expected one of" in message:
        allowed = message.split("expected one of", 1)[1].split("]", 1)[0].strip(" [")
        return UsageError(f"{key}={getattr(cause, 'value', None)!r}: allowed: {allowed}")
    return UsageError(f"bad config: {one_line(error)}")


def compose_config(overrides: Sequence[str], return_hydra_config: bool = False) -> DictConfig:
    """``conf/`` composed with the overrides, as Hydra's DictConfig (not yet validated as
    a whole: ``load_config`` does that)."""
    register_configs()
    _check_overrides(overrides)
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return compose(
                "config", overrides=list(overrides), return_hydra_config=return_hydra_config
            )
    except MissingConfigException as error:
        raise _unknown_preset(error) from None
    except (HydraException, OmegaConfBaseException, ValueError, OverflowError) as error:
        # OverflowError: an integer too large for a float field (OmegaConf converts it).
        raise _bad_value(error) from None
    except RecursionError:  # Hydra's parser and merge recurse once per bracket
        raise UsageError(f"bad config: {NESTED_TOO_DEEPLY}") from None
    except Exception as error:
        # Some hostile overrides trip Hydra's own asserts and type errors (``+=x``,
        # ``+hydra/launcher=[a,1]``, found by tests/unit/test_fuzz_inputs.py). conf/ itself
        # composes (tests/unit/test_config.py), so what fails here is the overrides.
        shown = " ".join(overrides)
        shown = shown if len(shown) <= 200 else f"{shown[:197]}..."
        raise UsageError(
            f"bad config: the overrides {shown!r} do not compose "
            f"({type(error).__name__}: {one_line(error) or 'no details'})"
        ) from None


def to_app_config(config: DictConfig) -> AppConfig:
    """The typed config of a composed one: OmegaConf checks every key, type and option,
    ``config.validation`` every range and cross-field rule."""
    try:
        typed = OmegaConf.to_object(config)
    except OmegaConfBaseException as error:
        raise _bad_value(error) from None
    except (ValueError, OverflowError) as error:
        raise UsageError(f"bad config: {one_line(error)}") from None
    except RecursionError:
        raise UsageError(f"bad config: {NESTED_TOO_DEEPLY}") from None
    if not isinstance(typed, AppConfig):
        raise UsageError(f"bad config: composed {type(typed).__name__}, not AppConfig")
    try:
        return validate(typed)
    except RecursionError:
        raise UsageError(f"bad config: {NESTED_TOO_DEEPLY}") from None


class _CheckedConfig:
    """The config ``check_config`` validated, kept for the one ``load_config`` call with the
    same overrides that follows it (the command's own), so checking first costs nothing."""

    overrides: tuple[str, ...] | None = None
    config: AppConfig | None = None


def check_config(overrides: Sequence[str]) -> None:
    """Validate the overrides now (raises ``UsageError``), before a command loads torch, Ray
    and PyBullet: bad input is refused in about a second instead of five."""
    _CheckedConfig.overrides = None
    _CheckedConfig.config = load_config(overrides)
    _CheckedConfig.overrides = tuple(overrides)


def load_config(overrides: Sequence[str]) -> AppConfig:
    """Compose ``conf/`` with overrides and return the validated ``AppConfig``."""
    if _CheckedConfig.overrides == tuple(overrides) and _CheckedConfig.config is not None:
        config = _CheckedConfig.config
        _CheckedConfig.overrides, _CheckedConfig.config = None, None  # one use: never stale
        return config
    return to_app_config(compose_config(overrides))


def to_yaml(config: AppConfig | DictConfig) -> str:
    """The config as YAML, as Hydra's ``--cfg job`` prints it."""
    node: Any = config if isinstance(config, DictConfig) else OmegaConf.structured(config)
    return OmegaConf.to_yaml(node)


def to_dict(config: AppConfig) -> dict[str, Any]:
    """The config as plain JSON-ready data (recorded with every run and checkpoint)."""
    return dataclasses.asdict(config)
