"""``designrl train-controller``: evolve the learned shared controller on the actor pool."""

from __future__ import annotations

from collections.abc import Sequence

from designrl.apps.controller_training_run import train_controller
from designrl.config.loading import load_config
from designrl.runtime.tracking import default_tracking_uri


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    summary = train_controller(config, progress=True)
    print(
        f"evolved {summary.generations} generations, {summary.trials} trials in "
        f"{summary.seconds / 60:.1f} min"
    )
    for key, value in sorted(summary.last_eval.items()):
        print(f"  {key}: {value:.3f}")
    print(f"checkpoint: {summary.checkpoint}")
    print(f"policy: {summary.policy} (drive with controller=learned controller.checkpoint=<it>)")
    if summary.run_id:
        store = default_tracking_uri(config.logger)
        print(f"MLflow run: {summary.run_id} (mlflow ui --backend-store-uri {store})")
    return 0
