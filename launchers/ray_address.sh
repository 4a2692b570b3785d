#!/usr/bin/env bash
# Join an existing Ray cluster (started with `ray start --head` and `ray start --address`):
#   RAY_ADDRESS=10.0.0.5:6379 RAY_AUTH_TOKEN=... launchers/ray_address.sh experiment=paper
# One rollout actor per CPU of the cluster (ray.num_actors=N to choose). The learner runs
# here, so run this on the head node or a machine on the cluster's network. Ray's `ray start`
# enables token authentication: give this process the cluster's token (RAY_AUTH_TOKEN, or
# RAY_AUTH_TOKEN_PATH to the token file). Point MLflow at a shared server so that every
# run lands in one place:
#   MLFLOW_TRACKING_URI=http://mlflow-host:5000 RAY_ADDRESS=... launchers/ray_address.sh -m seed=0,1,2
set -euo pipefail
: "${RAY_ADDRESS:?set RAY_ADDRESS=host:port of the cluster head}"
here="$(cd "$(dirname "$0")/.." && pwd)"
designrl="${DESIGNRL:-$here/.venv/bin/designrl}"
export RAY_AUTH_MODE="${RAY_AUTH_MODE:-token}"
exec "$designrl" train ray=cluster ray.address="$RAY_ADDRESS" "$@"
