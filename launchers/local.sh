#!/usr/bin/env bash
# The 2-core laptop mode: an embedded Ray runtime (one rollout actor per core, listening on
# 127.0.0.1 only) and a SQLite MLflow store ./mlflow.db. Arguments are Hydra overrides:
#   launchers/local.sh experiment=quick
#   launchers/local.sh -m dqn.lr=1e-3,3e-4 seed=0,1,2          # a sweep, jobs one by one
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
designrl="${DESIGNRL:-$here/.venv/bin/designrl}"
unset RAY_ADDRESS
exec "$designrl" train ray=local "$@"
