# A reduced evaluation for tests and quick looks.
classes: [low, mid, high]
terrains_per_class: 2
train_terrains: 2
truth_trials: 1
noise_floor: true
cache: true
cache_path: ""
bootstrap: 1000
hand_rule_height: 0.06
output_dir: evaluation
gifs: false
real_reliefs: [0.15]            # designrl bench real: patch reliefs (m)
real_patches: 2
