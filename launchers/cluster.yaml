# Ray's cluster launcher on machines you already have (no cloud): one head, some workers.
#   ray up launchers/cluster.yaml                      # install designrl, start Ray everywhere
#   ray exec launchers/cluster.yaml 'cd designrl && .venv/bin/designrl train ray=cluster experiment=paper'
#   ray attach launchers/cluster.yaml                  # a shell on the head
#   ray down launchers/cluster.yaml                    # stop Ray on every machine
# Fill in the IPs and the ssh user. Ray ships this file's schema; tests/test_launchers.py
# validates it against that schema.
cluster_name: designrl
provider:
  type: local
  head_ip: 10.0.0.5
  worker_ips: [10.0.0.6, 10.0.0.7]
auth:
  ssh_user: designrl
  # ssh_private_key: ~/.ssh/id_ed25519
# The local provider's workers are fixed: as many as worker_ips.
min_workers: 2
max_workers: 2
upscaling_speed: 1.0
idle_timeout_minutes: 60
file_mounts:
  # This checkout, synced to every machine (run `ray up` from the repository root).
  ~/designrl: .
rsync_exclude: [".venv", "mlflow.db", "mlruns", "multirun", "outputs", "checkpoints"]
setup_commands:
  # Each machine installs the same pinned packages (torch CPU build, ray 2.60.0, ...).
  - cd ~/designrl && make install
# Ray listens on the node's cluster IP with token authentication (Ray's default for
# `ray start`); the dashboard stays on the head's loopback: reach it with `ray dashboard
# launchers/cluster.yaml` (an ssh tunnel). These machines' Ray processes belong to this
# cluster: add `ray stop` before `ray start` only if nobody else runs Ray on them.
head_start_ray_commands:
  - >-
    ~/designrl/.venv/bin/ray start --head --port=6379 --dashboard-host=127.0.0.1
    --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
worker_start_ray_commands:
  - ~/designrl/.venv/bin/ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
