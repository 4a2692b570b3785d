# @package _global_
# Smoke run: a tiny budget through the real Ray, PyBullet and MLflow paths.
experiment_name: quick
trials: 1
sim:
  control_steps: 40
train:
  episodes: 60
  learning_starts: 10
  log_interval: 5
  checkpoint_interval: 30
  eval_interval: 30
  eval_terrains: 2
  calibration_terrains: 2
dqn:
  batch_size: 32
  temperature_decay_fraction: 0.5
replay:
  capacity: 1000
