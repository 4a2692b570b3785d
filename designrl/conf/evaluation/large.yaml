# designrl evaluate on a space too big to simulate whole on every course (experiment=large):
# 1296 designs at 3 trials cost about 9 core-minutes per course, so the exhaustive truth
# covers the Table 1 courses and 2 held-out courses per class, each twice (noise floor).
# designrl bench search judges the selector on more courses, against a "best known".
classes: [low, mid, high]
terrains_per_class: 2
train_terrains: 2
truth_trials: 3
noise_floor: true
cache: true
cache_path: ""
bootstrap: 10000
hand_rule_height: 0.06
output_dir: evaluation
gifs: false
real_reliefs: [0.15, 0.5]            # designrl bench real: patch reliefs (m)
real_patches: 6
