"""``designrl calibrate checkpoint=PATH``: refit a trained network's uncertainty model on
``train.calibration_terrains`` fresh courses, in place, without training again.

A training run calibrates once, after its last episode. Eight courses proved too few
(``docs/benchmarks-and-results.md``, calibration on more courses): this refits a finished
network, a training checkpoint or a network-only one such as the reference network, on as
many courses as asked. The courses are those the run itself calibrates on (its seed, its
training course distribution and trials, refused if this config's differ), so refitting on
8 gives back the run's own model and 32 extends its 8.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from designrl.apps.training_run import calibrate_network
from designrl.config.loading import load_config
from designrl.config.records import differences, merged_over
from designrl.config.schema import AppConfig
from designrl.errors import UsageError, first_line
from designrl.rl.checkpoint import entry, load_checkpoint, save_checkpoint
from designrl.rl.rollouts import make_rollout_pool
from designrl.rl.uncertainty import calibration_count, write_samples
from designrl.runtime.files import atomic_write
from designrl.runtime.tracking import git_commit
from designrl.select.reference import REFERENCE_DIR, reference_path
from designrl.select.selector import check_compatible, selector_from_payload
from designrl.sim.factory import make_design_space

PROVENANCE = "provenance.json"


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    if not config.checkpoint:
        raise UsageError("checkpoint=None: give a checkpoint file (training or network-only)")
    courses = config.train.calibration_terrains
    if courses < 1:
        raise UsageError(f"train.calibration_terrains={courses}: calibrate needs at least 1")
    path = Path(config.checkpoint)
    source = f"checkpoint {path}"
    # Every rule a checkpoint must meet, the match with this config's space, grid,
    # controller, courses and trials, and the files to write: all checked before a
    # simulation runs or a byte is written.
    payload = load_checkpoint(path)
    selector = selector_from_payload(payload, source)
    space = make_design_space(config)
    check_compatible(selector, space, config.train.terrain.observation, config.controller)
    recorded = json.loads(entry(payload, "config", str, source))
    if not isinstance(recorded, dict):
        raise UsageError(f"{source}: not a usable designrl checkpoint: 'config' is not a mapping")
    seed = _check_like_the_run(recorded, config, source)
    provenance = _reference_provenance(path, space.name)
    for target in [path, *([path.parent / PROVENANCE] if provenance is not None else [])]:
        if not os.access(target, os.W_OK) or not os.access(target.parent, os.W_OK):
            raise UsageError(f"checkpoint={config.checkpoint!r}: cannot write {target} there")
    per_course = calibration_count(len(space.valid_designs()), config.train.calibration_designs)
    print(
        f"calibrating {path} on {courses} courses of seed {seed}, {per_course} designs each, "
        f"{config.trials_per_design()} trials"
    )
    pool, _ = make_rollout_pool(config)
    try:
        model, samples = calibrate_network(config, pool, selector.network, space, seed)
    finally:
        pool.close()
    payload["uncertainty"] = model.to_json()
    save_checkpoint(payload, path)
    kept = write_samples(path, model, samples)
    if provenance is not None:
        provenance["uncertainty_refit"] = {
            # The path from the folder above the package: the repository's root.
            "command": "designrl calibrate checkpoint="
            f"{path.resolve().relative_to(REFERENCE_DIR.parents[2])} "
            f"train.calibration_terrains={courses} "
            f"train.calibration_fit={config.train.calibration_fit}",
            "courses": courses,
            "fit": str(config.train.calibration_fit),
            "trials": config.trials_per_design(),
            "commit": git_commit(),
            "refit": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        }
        with atomic_write(path.parent / PROVENANCE) as temporary:
            temporary.write_text(json.dumps(provenance, indent=2) + "\n")
    print(
        f"uncertainty refit: {model.formula()}; "
        f"on its own courses {100 * model.within_1std:.1f} % within 1 std, "
        f"{100 * model.within_2std:.1f} % within 2; written to {path}, its samples to "
        f"{kept}"
    )
    return 0


def _check_like_the_run(recorded: dict[str, Any], config: AppConfig, source: str) -> int:
    """The run's seed, once this config's training courses and trials are the run's: the
    calibration courses are drawn from them, so other ones would fit another model than
    the run's own calibration (refitting on its count of courses gives that model back)."""
    seed = recorded.get("seed")
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise UsageError(f"{source}: not a usable designrl checkpoint: its config has no seed")
    train = recorded.get("train")
    theirs = train.get("terrain") if isinstance(train, dict) else None
    if not isinstance(theirs, dict):
        raise UsageError(f"{source}: not a usable designrl checkpoint: no train.terrain")
    mine = json.loads(json.dumps(dataclasses.asdict(config.train.terrain), default=str))
    theirs = merged_over(mine, theirs)
    # The seed is not compared: every calibration course gets its own from the run's.
    for key in differences(theirs, mine):
        if key != "seed":
            found, wanted = (_at(tree, key) for tree in (theirs, mine))
            raise UsageError(
                f"{source}: trained on train.terrain.{key}={found!r}, this config has "
                f"{wanted!r}: calibrate on the run's own course distribution"
            )
    sim = recorded.get("sim")
    trials = recorded.get("trials")
    if trials is None and isinstance(sim, dict):
        trials = sim.get("trials")
    if trials != config.trials_per_design():
        raise UsageError(
            f"{source}: trained with {trials!r} trials per design, this config has "
            f"trials={config.trials_per_design()}: calibrate with the run's own"
        )
    return seed


def _reference_provenance(path: Path, space: str) -> dict[str, Any] | None:
    """A shipped reference network's provenance, which records the refit (None for any
    other checkpoint); read before any simulation so that a broken one costs nothing."""
    if path.resolve() != reference_path(space).resolve():
        return None
    try:
        provenance = json.loads((path.parent / PROVENANCE).read_text())
    except (OSError, ValueError) as error:
        raise UsageError(f"{path.parent / PROVENANCE}: unreadable ({first_line(error)})") from None
    if not isinstance(provenance, dict):
        raise UsageError(f"{path.parent / PROVENANCE}: not a JSON object")
    return provenance


def _at(tree: Any, dotted: str) -> Any:
    """The value at a dotted key of nested dicts (None where the path ends early)."""
    for part in dotted.split("."):
        tree = tree.get(part) if isinstance(tree, dict) else None
    return tree
