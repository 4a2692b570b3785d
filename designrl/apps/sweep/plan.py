"""Planning a sweep: every job's overrides expanded as Hydra's basic sweeper will launch
them, and every job's config composed and validated before the first job starts."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException

from designrl.config.loading import compose_config, load_config
from designrl.config.schema import AppConfig
from designrl.errors import UsageError
from designrl.rl.trainer import SUMMARY_METRICS


def _job_overrides(overrides: Sequence[str]) -> tuple[list[list[str]], Any]:
    """(each job's overrides, the composed config with its hydra node).

    For Hydra's basic sweeper the jobs are expanded exactly as it will launch them: its
    ``hydra.sweeper.params`` first, the command line after them, the last value of a key
    winning. An optimizing sweeper (Optuna) draws its jobs as it goes: only the fixed part
    can be checked ahead.
    """

    parser = OverridesParser.create()
    try:
        parsed = parser.parse_overrides(list(overrides))
    except HydraException as error:
        raise UsageError(f"bad sweep override: {str(error).splitlines()[0]}") from None
    fixed = [str(o.input_line) for o in parsed if not o.is_sweep_override()]
    load_config(fixed)  # a bad key or type in the fixed part: one line, before anything runs
    composed = compose_config(fixed, return_hydra_config=True)
    if not str(composed.hydra.sweeper._target_).endswith("BasicSweeper"):
        return [fixed], composed
    params = [f"{k}={v}" for k, v in (composed.hydra.sweeper.get("params") or {}).items()]
    try:
        batches = BasicSweeper.split_arguments(parser.parse_overrides([*params, *overrides]), None)
    except HydraException as error:
        raise UsageError(f"bad sweep override: {str(error).splitlines()[0]}") from None
    return [list(job) for batch in batches for job in batch], composed


def validate_sweep(overrides: Sequence[str]) -> int:
    """Compose and check every job's config before the sweep starts; returns the job count
    (1 for an optimizing sweeper, whose jobs are drawn as it goes)."""

    jobs, composed = _job_overrides(overrides)
    sweeper = composed.hydra.sweeper
    for job in jobs:
        config: AppConfig = load_config(job)
        where = f" (job {' '.join(job)})" if job else ""
        if config.resume:
            raise UsageError(
                f"resume={config.resume!r}: a sweep starts new runs; resume one run "
                "at a time with `designrl train resume=...`"
            )
        if config.sweep.metric not in SUMMARY_METRICS:
            raise UsageError(
                f"sweep.metric={config.sweep.metric!r}: allowed: {', '.join(SUMMARY_METRICS)}"
            )
        train = config.train
        if config.sweep.metric.startswith("eval/") and (
            train.eval_terrains < 1 or train.episodes < train.eval_interval
        ):
            raise UsageError(
                f"sweep.metric={config.sweep.metric!r} needs an evaluation, but train.episodes="
                f"{train.episodes} < train.eval_interval={train.eval_interval} or "
                f"train.eval_terrains={train.eval_terrains}{where}"
            )
    direction = sweeper.get("direction")
    if direction is not None:
        direction = str(getattr(direction, "name", direction)).rsplit(".", 1)[-1]
        wanted = str(composed.sweep.direction)
        if direction != wanted:
            raise UsageError(
                f"hydra.sweeper.direction={direction!r} disagrees with sweep.direction="
                f"{wanted!r}: the sweeper would optimize the other way"
            )
    return len(jobs)
