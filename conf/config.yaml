# Root config of every designrl command. Each group below is one concern; its schema is the
# dataclass of the same name in designrl/config.py, so unknown keys and wrong types fail early.
defaults:
  - app_schema
  - design_space: symmetric
  - robot: hebi
  - terrain: mid
  - terrain@train.terrain: random
  - sim: default
  - controller: scripted
  - dqn: default
  - replay: prioritized
  - train: default
  - ray: local
  - logger: mlflow
  - evaluation: default
  - _self_
  # Experiment presets (conf/experiment/) override the groups above: experiment=quick.
  - experiment: null
  # Search spaces for `designrl train -m hparams_search=NAME` (conf/hparams_search/).
  - hparams_search: null

design: lwl        # simulate: module letters front to back
output: table      # table | json
seed: 0            # run seed: trial perturbations, training courses, network init
trials: null       # trials per design; null takes sim.trials
plot: null         # rank: also write a PNG of the ranking and the height map to this path
experiment_name: default
resume: null       # train: checkpoint path or MLflow run id to continue
checkpoint: null   # select: checkpoint path or MLflow run id of a training run
k: 5               # select: designs to show
samples: 100       # select: M, the sampling tree's batch
mode: sample       # select: sample (the paper's sampling tree) | exhaustive
render: null       # simulate: gif | mp4, records the first trial headless (TinyRenderer)
render_file: null  # simulate: path of the recording (default <design>_<terrain>_seed<N>.<ext>)

soak:                            # designrl bench soak
  minutes: 10
  kill_interval_s: 60
  sample_interval_s: 10

sweep:
  metric: eval/greedy_distance   # ranks the jobs of `train -m`; Optuna optimizes it
  direction: maximize

hydra:
  job:
    chdir: false                 # the MLflow store and checkpoints stay relative to where you ran
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
