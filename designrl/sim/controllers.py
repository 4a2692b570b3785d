"""Which controller drives: the scripted gait, the learned modular policy, or a plug-in,
and the identity each gives its results (the simulation cache's key and every DQN
checkpoint record it, so a ranking is never read against another controller's results).

A plug-in is any ``Controller`` (``designrl.sim.control``) that a function builds from the
controller, leg and wheel configs: ``controller.name=<yours>
controller.factory=package.module:function`` (docs: "Plugging in a controller").
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from designrl.config.schema import CONTROLLER_CHOICE_KEYS, ControllerConfig, LegConfig, WheelConfig
from designrl.errors import UsageError, first_line
from designrl.sim.control import Controller, ScriptedController
from designrl.sim.modular_policy import ModularPolicy
from designrl.sim.policy_file import PolicyFile, read_policy

SHIPPED_POLICY = Path(__file__).resolve().parent / "learned_controller" / "policy.json"
BUILT_IN = ("scripted", "learned")
# What a Controller must have (``designrl.sim.control.Controller``).
PROTOCOL = ("reset", "nominal", "standing_height", "act")

ControllerFactory = Callable[[ControllerConfig, LegConfig, WheelConfig], Controller]


def policy_path(config: ControllerConfig) -> Path:
    """The policy file ``controller=learned`` drives with."""
    if not config.checkpoint:
        return SHIPPED_POLICY
    try:
        return Path(config.checkpoint).expanduser()
    except RuntimeError as error:  # ~user that does not exist
        raise UsageError(f"controller.checkpoint={config.checkpoint!r}: {error}") from None


@lru_cache(maxsize=8)
def _read_cached(path: Path, inode: int, size: int, mtime_ns: int) -> PolicyFile:
    return read_policy(path)


def load_policy(config: ControllerConfig) -> PolicyFile:
    """The policy file of a ``learned`` config, read once per process while it is unchanged."""
    path = policy_path(config)
    if not config.checkpoint and not path.is_file():
        raise UsageError(
            "controller=learned: no learned policy ships with this installation yet; train "
            "one (designrl train-controller) and pass controller.checkpoint=<its policy.json>"
        )
    try:
        status = path.stat()
    except OSError:
        return read_policy(path)  # refuses it in one line
    return _read_cached(path, status.st_ino, status.st_size, status.st_mtime_ns)


def _plug_in(config: ControllerConfig) -> ControllerFactory:
    if not config.factory:
        raise UsageError(
            f"controller.name={config.name!r}: allowed: {', '.join(BUILT_IN)}, or a plug-in's "
            "name with controller.factory=package.module:function"
        )
    module_name, _, attribute = config.factory.partition(":")
    if not module_name or not attribute:
        raise UsageError(f"controller.factory={config.factory!r}: must be package.module:function")
    try:
        module = importlib.import_module(module_name)
    except Exception as error:  # the user's module: whatever its import raises
        raise UsageError(
            f"controller.factory={config.factory!r}: cannot import {module_name}: "
            f"{type(error).__name__}: {first_line(error)}"
        ) from None
    factory = getattr(module, attribute, None)
    if not callable(factory):
        raise UsageError(
            f"controller.factory={config.factory!r}: {module_name} has no function {attribute!r}"
        )
    return factory  # type: ignore[no-any-return]


def _built_by_plug_in(config: ControllerConfig, leg: LegConfig, wheel: WheelConfig) -> Controller:
    try:
        controller = _plug_in(config)(config, leg, wheel)
    except UsageError:
        raise
    except Exception as error:
        raise UsageError(
            f"controller.factory={config.factory!r} failed: {type(error).__name__}: "
            f"{first_line(error)}"
        ) from None
    missing = [m for m in PROTOCOL if not callable(getattr(controller, m, None))]
    if missing:
        raise UsageError(
            f"controller.factory={config.factory!r} returned a {type(controller).__name__}, "
            f"not a Controller (no {', '.join(missing)})"
        )
    return controller


def make_controller(
    config: ControllerConfig, leg: LegConfig, wheel: WheelConfig, policy: PolicyFile | None = None
) -> Controller:
    """The controller a config names; ``policy``: a learned controller's policy, already
    read (else read from ``controller.checkpoint``)."""
    if config.factory and config.name in BUILT_IN:
        raise UsageError(
            f"controller.factory={config.factory!r} is for a plug-in; controller.name="
            f"{config.name!r} is built in (name the plug-in, or drop the factory)"
        )
    if config.name == "scripted":
        return ScriptedController(config, leg, wheel)
    if config.name == "learned":
        policy = policy or load_policy(config)
        return ModularPolicy(policy.base, leg, wheel, policy.shape, policy.parameters)
    return _built_by_plug_in(config, leg, wheel)


def controller_identity(config: ControllerConfig) -> dict[str, Any]:
    """What names a controller's behaviour: the scripted gait by its constants (the config
    says it all), a learned policy by its file's hash, a plug-in by its factory and
    options (change its code: change its name)."""
    if config.name == "learned":
        return {"name": "learned", "policy_sha256": load_policy(config).sha256}
    return identity_from_record(dataclasses.asdict(config))


def identity_from_record(recorded: Mapping[str, Any]) -> dict[str, Any]:
    """The identity of a controller section as a run recorded it (a checkpoint written
    before checkpoints recorded identities holds only its config). A learned one's policy
    hash cannot be known from its path: it is ``None``, which matches no controller."""
    if recorded.get("name") == "learned":
        return {"name": "learned", "policy_sha256": recorded.get("policy_sha256")}
    identity = {k: v for k, v in recorded.items() if k not in CONTROLLER_CHOICE_KEYS}
    if recorded.get("factory"):
        options = recorded.get("options") or {}
        identity |= {
            "factory": recorded["factory"],
            # A damaged record's options are compared as they are (and match nothing).
            "options": dict(options) if isinstance(options, dict) else options,
        }
    return identity


def describe_identity(identity: Mapping[str, Any]) -> str:
    if identity.get("name") == "learned":
        digest = identity.get("policy_sha256")
        return f"learned (policy {str(digest)[:12]})" if digest else "learned (policy unrecorded)"
    return str(identity.get("name"))


def identity_mismatch(theirs: Mapping[str, Any], mine: Mapping[str, Any]) -> str | None:
    """How a recorded controller identity differs from this config's, in a few words
    (None: they are the same)."""
    if theirs == mine:
        return None
    if theirs.get("name") != mine.get("name") or theirs.get("name") == "learned":
        return (
            f"trained with controller {describe_identity(theirs)}; this config drives with "
            f"{describe_identity(mine)}"
        )
    key = sorted(k for k in set(theirs) | set(mine) if theirs.get(k) != mine.get(k))[0]
    return (
        f"trained with controller {describe_identity(theirs)} at controller.{key}="
        f"{theirs.get(key)!r}; this config has {mine.get(key)!r}"
    )
