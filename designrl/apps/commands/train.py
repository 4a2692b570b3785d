"""``designrl train``: one training run, or a Hydra multirun sweep with ``-m``."""

from __future__ import annotations

from collections.abc import Sequence

from designrl.apps.help import MULTIRUN_FLAGS
from designrl.apps.sweep.runner import run_sweep
from designrl.apps.training_run import train
from designrl.config.loading import load_config
from designrl.runtime.tracking import default_tracking_uri


def run(overrides: Sequence[str]) -> int:
    if any(flag in overrides for flag in MULTIRUN_FLAGS):
        return run_sweep([o for o in overrides if o not in MULTIRUN_FLAGS])
    config = load_config(overrides)
    summary = train(config, progress=True)
    print(
        f"trained {summary.episodes} episodes, {summary.updates} updates, "
        f"{summary.evals_per_s:.2f} evaluations/s, actor utilization "
        f"{summary.actor_utilization:.2f}, actor restarts {summary.restarts}"
    )
    for key, value in summary.last_eval.items():
        print(f"  {key}: {value:.3f}")
    print(f"checkpoint: {summary.checkpoint}")
    if summary.run_id:
        store = default_tracking_uri(config.logger)
        print(
            f"MLflow run: {summary.run_id} (mlflow ui --backend-store-uri {store}, "
            f"or designrl train resume={summary.run_id})"
        )
    return 0
