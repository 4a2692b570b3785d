# designrl evaluate: Table 1 courses (one per class) plus held-out courses per class.
classes: [low, mid, high]
terrains_per_class: 20
train_terrains: 10
trials: 3
hand_rule_height: 0.06
output_dir: evaluation
gifs: true
