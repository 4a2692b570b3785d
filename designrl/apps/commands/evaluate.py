"""``designrl evaluate``: the selector against exhaustive simulation on the actor pool."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Sequence

from designrl.apps.commands.json_output import stdout_for_json_only
from designrl.apps.evaluation_run import evaluate
from designrl.config.loading import load_config
from designrl.config.schema import Output
from designrl.evaluate.report import json_summary, markdown


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    as_json = config.output is Output.json
    with stdout_for_json_only() if as_json else contextlib.nullcontext():
        report, folder, run_id = evaluate(config, progress=True)
    if as_json:
        print(json.dumps(json_summary(report)))
        return 0
    print(markdown(report))
    print(f"written to {folder}")
    if run_id:
        print(f"MLflow run: {run_id}")
    return 0
