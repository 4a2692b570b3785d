# The default experiment (`make run`); its measured wall time is in the README's headline table.
episodes: 3000           # the learning curves level off by here (bench curve)
learning_starts: 100
in_flight_per_actor: 2
log_interval: 10
checkpoint_interval: 250
eval_interval: 500
eval_terrains: 4
calibration_terrains: 64  # 8 left one seed in three far too narrow; 64 are decidedly closer than 32 (docs: calibration on more courses)
calibration_designs: 144  # per course, drawn at random when the space has more (0: all)
calibration_bands: [0.03, 0.06, 0.10]  # steps (m) between the uncertainty's course-height bands ([]: the step-proportional model)
calibration_fit: coverage  # each floor set so that 68.3 % of its errors lie within 1 std (or likelihood: Gaussian)
mirror: false
snapshots: []
checkpoint_dir: checkpoints
deterministic: false
learner_threads: 1
