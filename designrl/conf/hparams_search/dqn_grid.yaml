# @package _global_
# Grid over the main DQN settings (2 x 2 x 2 x 2 = 16 jobs):
#   designrl train -m hparams_search=dqn_grid
# Add seeds with `seed=0,1,2` on the command line; each job is a child MLflow run of the
# sweep's parent run, ranked by sweep.metric.
hydra:
  sweeper:
    params:
      dqn.lr: 1e-3,3e-4
      dqn.batch_size: 64,128
      dqn.target_update_interval: 50,200
      replay: prioritized,uniform
