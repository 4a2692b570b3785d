# @package _global_
# Bayesian search (Optuna's TPE) over the main DQN settings, maximizing sweep.metric:
#   designrl train -m hparams_search=dqn_optuna [hydra.sweeper.n_trials=20]
# Optuna sees each job's final sweep.metric (eval/greedy_distance by default: the distance the
# greedy design travels on the held-out evaluation courses); its direction follows
# sweep.direction. Narrow or widen the ranges below, or add params, as for any Optuna sweep.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

hydra:
  sweeper:
    direction: ${sweep.direction}
    study_name: dqn_optuna
    storage: null
    n_trials: 20
    n_jobs: 1
    sampler:
      seed: 0
      n_startup_trials: 5
    params:
      dqn.lr: tag(log, interval(1e-4, 3e-3))
      dqn.batch_size: choice(64, 128, 256)
      dqn.target_update_interval: int(interval(25, 400))
      dqn.temperature_end: interval(0.5, 3.0)
      replay.alpha: interval(0.0, 1.0)
