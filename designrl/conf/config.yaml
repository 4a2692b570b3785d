# Root config of every designrl command. Each group below is one concern; its schema is the
# dataclass of the same name in designrl/config/schema.py, so unknown keys and wrong types fail early.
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
verify: 0          # select: simulate this many most hopeful designs, rank them first
render: null       # simulate: gif | mp4, records the first trial headless (TinyRenderer)
render_file: null  # simulate: path of the recording (default <design>_<terrain>_seed<N>.<ext>)
gui: browser       # explore: browser (a web app on 127.0.0.1) | pybullet (PyBullet's window)

explore:                         # designrl explore
  host: 127.0.0.1                # loopback only; anything else is reachable by others, unauthenticated
  port: null                     # null: 8765, or a free port when 8765 is taken
  height_range: [0.0, 0.2]       # height slider (m); the network was trained on 0-0.15
  density_range: [0.3, 8.0]      # density slider (blocks per square metre)
  height: 0.03
  density: 2.0
  samples: 100                   # M of the sampling tree
  shown: 10                      # designs in the chart
  trials: 3                      # live-view trials per selected design
  speed: 1.0                     # live view playback speed (1: real time)
  frame_size: [320, 240]
  max_upload_mb: 32
  max_seconds: null              # gui=pybullet: close after this long (null: when closed)

soak:                            # designrl bench soak
  minutes: 10
  kill_interval_s: 60
  sample_interval_s: 10

curve:                           # designrl bench curve: quality against training episodes
  seeds: [0, 1, 2]
  episodes: [500, 1000, 2000, 3000]
  variants:                      # add one: +curve.variants.<name>=['key=value',...]
    default: []
    authors: [replay=uniform, dqn.double_q=false, dqn.batch_size=250, dqn.heads=1]
    one_head: [dqn.heads=1]        # the default before the ablation
    ensemble: [dqn.heads=5]
    thompson: [dqn.heads=5, dqn.exploration=thompson]
    mirror: [dqn.heads=5, train.mirror=true]        # the levers, each on the ensemble
    replay_ratio_4: [dqn.heads=5, dqn.updates_per_episode=4]
    terminal_squared: [dqn.heads=5, dqn.terminal_loss=squared]
    grid_coarse: [dqn.heads=5, 'train.terrain.observation.shape=[25,10]']   # 0.64 x 0.4 m cells
    grid_fine: [dqn.heads=5, 'train.terrain.observation.shape=[100,40]']    # 0.16 x 0.1 m cells
    pooled: [dqn.heads=5, dqn.global_pool=true]     # convolution channels' max and mean over the grid
    averaged: [dqn.heads=5, dqn.weight_average=0.995]  # the trained network: an EMA of the weights
    trials6: [dqn.heads=5, trials=6]                # 6 trials per training episode instead of 3
    wide: [dqn.heads=5, 'dqn.conv_channels=[16,32]', 'dqn.hidden_sizes=[256,256]']  # twice the channels and width
    pool500: [dqn.heads=5, train.course_pool=500]    # a fixed pool of 500 training courses, about 6 designs each
  run: [default, authors]        # the variants compared
  output_dir: curves

search:                          # designrl bench search: the selector against per-terrain search
  budgets: [10, 30, 100, 300]    # simulations per course
  courses_per_class: 3
  repeats: 5                     # runs of each search per course
  trials: 3
  verify: [3, 10]                # the selector with verify=K
  samples: [100, 1000]           # the sampling tree's top design at these M
  best_known_courses_per_class: 5  # more courses, judged against a 300-simulation TPE search
  best_known_budget: 300
  tpe_multivariate: true         # TPE models the slots jointly: it repeats itself half as often

surrogate:                       # designrl bench surrogate: the selector against a fitted surrogate
  simulations: 3000              # each surrogate's: every valid design on simulations // designs courses
  seeds: [0, 1, 2]               # one surrogate per seed, each on courses of its own
  model: trees                   # trees | network (the Q-network's architecture, regressed)
  output_dir: surrogate

es:                              # designrl train-controller: evolution strategies for the controller
  generations: 300
  population: 16                 # noise vectors; each with both signs, plus the mean: 33 members
  sigma: 0.05
  learning_rate: 0.02
  weight_decay: 0.005            # pull toward 0, the scripted gait
  pairs: 8                       # (design, course) pairs every member is scored on, per generation
  trials: 1
  designs: []                    # empty: every valid design
  hidden: 0                      # 0: linear reflexes
  eval_interval: 10              # generations between evaluations on fixed courses
  eval_courses: 2
  eval_trials: 2
  checkpoint_dir: controller_checkpoints

sweep:
  metric: eval/greedy_distance   # ranks the jobs of `train -m`; Optuna optimizes it
  direction: maximize

hydra:
  job:
    chdir: false                 # the MLflow store and checkpoints stay relative to where you ran
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
