# designrl evaluate: Table 1 courses (one per class) plus held-out courses per class.
# truth_trials is chosen by `designrl bench truth` (the simulator's regret against itself).
classes: [low, mid, high]
terrains_per_class: 30
train_terrains: 10
truth_trials: 10
noise_floor: true
cache: true
cache_path: ""
bootstrap: 10000
hand_rule_height: 0.06
output_dir: evaluation
gifs: true
real_reliefs: [0.15, 0.5]            # designrl bench real: patch reliefs (m)
real_patches: 6
