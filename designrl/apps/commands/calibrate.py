"""``designrl calibrate checkpoint=PATH``: refit a trained network's uncertainty model on
``train.calibration_terrains`` fresh courses, in place, without training again.

A training run calibrates once, after its last episode. Eight courses proved too few
(``docs/benchmarks-and-results.md``, calibration on more courses): this refits a finished
network, a training checkpoint or a network-only one such as the reference network, on as
many courses as asked. The courses are those a training run with the checkpoint's own seed
calibrates on, so refitting on 8 gives back the run's own model and 32 extends its 8.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path

from designrl.config.loading import load_config
from designrl.errors import UsageError
from designrl.rl.checkpoint import entry, load_checkpoint, save_checkpoint
from designrl.rl.rollouts import make_rollout_pool
from designrl.rl.uncertainty import calibrate_on_pool, calibration_count
from designrl.runtime.tracking import git_commit
from designrl.select.reference import reference_path
from designrl.select.selector import check_compatible, selector_from_checkpoint
from designrl.sim.cache import simulator_key
from designrl.sim.factory import make_design_space


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    if not config.checkpoint:
        raise UsageError("checkpoint=None: give a checkpoint file (training or network-only)")
    courses = config.train.calibration_terrains
    if courses < 1:
        raise UsageError(f"train.calibration_terrains={courses}: calibrate needs at least 1")
    path = Path(config.checkpoint)
    source = f"checkpoint {path}"
    # Every rule a checkpoint must meet, and the match with this config's space, grid and
    # controller, checked before a simulation runs or a byte is written.
    selector = selector_from_checkpoint(path)
    space = make_design_space(config)
    check_compatible(selector, space, config.train.terrain.observation, config.controller)
    payload = load_checkpoint(path)
    recorded = json.loads(entry(payload, "config", str, source))
    seed = recorded.get("seed") if isinstance(recorded, dict) else None
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise UsageError(f"{source}: not a usable designrl checkpoint: its config has no seed")
    per_course = calibration_count(len(space.valid_designs()), config.train.calibration_designs)
    print(
        f"calibrating {path} on {courses} courses of seed {seed}, {per_course} designs each, "
        f"{config.trials_per_design()} trials"
    )
    pool, _ = make_rollout_pool(config)
    try:
        model = calibrate_on_pool(
            pool,
            selector.network,
            space,
            config.train.terrain,
            courses,
            config.trials_per_design(),
            seed,
            simulator_key(config),
            config.train.calibration_designs,
        )
    finally:
        pool.close()
    payload["uncertainty"] = model.to_json()
    save_checkpoint(payload, path)
    _note_in_provenance(path, space.name, courses, config.trials_per_design())
    print(
        f"uncertainty refit: std = sqrt(({model.scale:.3g} x spread)^2 + {model.floor:.3g}^2) m; "
        f"on its own courses {100 * model.within_1std:.1f} % within 1 std, "
        f"{100 * model.within_2std:.1f} % within 2; written to {path}"
    )
    return 0


def _note_in_provenance(path: Path, space: str, courses: int, trials: int) -> None:
    """A shipped reference network's provenance says its uncertainty was refit, and how."""
    if path.resolve() != reference_path(space).resolve():
        return
    provenance_file = path.parent / "provenance.json"
    provenance = json.loads(provenance_file.read_text())
    provenance["uncertainty_refit"] = {
        "command": f"designrl calibrate train.calibration_terrains={courses}",
        "courses": courses,
        "trials": trials,
        "commit": git_commit(),
        "refit": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
    provenance_file.write_text(json.dumps(provenance, indent=2) + "\n")
