#!/usr/bin/env bash
# SLURM: a Ray head on the first node of the allocation, a Ray worker on each other node,
# then `designrl train` on the head against that cluster. Arguments are Hydra overrides:
#   sbatch launchers/slurm.sbatch experiment=paper
#   sbatch --nodes=4 launchers/slurm.sbatch -m dqn.lr=1e-3,3e-4 seed=0,1,2 hydra/launcher=joblib
# Set DESIGNRL_VENV to the virtual environment on the shared file system (default: ./.venv)
# and MLFLOW_TRACKING_URI to a shared MLflow server (default: ./mlflow.db beside the job);
# RAY_TEMP_DIR puts Ray's session files somewhere other than /tmp/ray (node-local scratch).
#SBATCH --job-name=designrl
#SBATCH --nodes=3
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
#SBATCH --output=designrl-%j.log
set -euo pipefail

venv="${DESIGNRL_VENV:-$PWD/.venv}"
cpus="${SLURM_CPUS_PER_TASK:-1}"
port="${RAY_PORT:-6379}"
# Ray's `ray start` requires a token; every node and the driver get this job's own one.
export RAY_AUTH_MODE=token
export RAY_AUTH_TOKEN="${RAY_AUTH_TOKEN:-$("$venv/bin/python" -c 'import secrets; print(secrets.token_hex(32))')}"

mapfile -t nodes < <(scontrol show hostnames "$SLURM_JOB_NODELIST")
node_ip() { srun --nodes=1 --ntasks=1 -w "$1" hostname --ip-address | awk '{print $1}'; }
head_ip="$(node_ip "${nodes[0]}")"
echo "designrl: Ray head on ${nodes[0]} ($head_ip:$port), ${#nodes[@]} nodes x $cpus CPUs"

pids=()
cleanup() { for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done; wait || true; }
trap cleanup EXIT

srun --nodes=1 --ntasks=1 -w "${nodes[0]}" "$venv/bin/ray" start --head --block \
  --node-ip-address="$head_ip" --port="$port" --num-cpus="$cpus" \
  --include-dashboard=false --disable-usage-stats ${RAY_TEMP_DIR:+--temp-dir="$RAY_TEMP_DIR"} &
pids+=($!)
"$venv/bin/python" - "$head_ip:$port" 1 <<'PY'
import sys, time, ray
deadline = time.time() + 300
while True:
    try:
        ray.init(address=sys.argv[1], _node_ip_address=sys.argv[1].rsplit(":", 1)[0],
                 logging_level="ERROR", log_to_driver=False)
        break
    except Exception:
        if time.time() > deadline:
            raise
        time.sleep(2)
PY
for node in "${nodes[@]:1}"; do
  srun --nodes=1 --ntasks=1 -w "$node" "$venv/bin/ray" start --block \
    --address="$head_ip:$port" --node-ip-address="$(node_ip "$node")" --num-cpus="$cpus" \
    --disable-usage-stats &
  pids+=($!)
done
# Wait until every node has joined, so that one rollout actor starts per CPU of all of them.
"$venv/bin/python" - "$head_ip:$port" "${#nodes[@]}" <<'PY'
import sys, time, ray
address, wanted = sys.argv[1], int(sys.argv[2])
ray.init(address=address, _node_ip_address=address.rsplit(":", 1)[0],
         logging_level="ERROR", log_to_driver=False)
deadline = time.time() + 300
while sum(node["Alive"] for node in ray.nodes()) < wanted:
    if time.time() > deadline:
        sys.exit(f"designrl: only {sum(n['Alive'] for n in ray.nodes())} of {wanted} Ray nodes joined")
    time.sleep(2)
print(f"designrl: {wanted} Ray nodes, {int(ray.cluster_resources()['CPU'])} CPUs")
PY

"$venv/bin/designrl" train ray=cluster ray.address="$head_ip:$port" \
  ray.node_ip_address="$head_ip" "$@"
