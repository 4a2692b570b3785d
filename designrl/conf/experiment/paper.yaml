# @package _global_
# The authors' budget: 15000 episodes, 3 trials per design, batch 250, target sync every 100.
experiment_name: paper
trials: 3
train:
  episodes: 15000
  checkpoint_interval: 500
  eval_interval: 1000
dqn:
  batch_size: 250
  target_update_interval: 100
replay:
  capacity: 15000
