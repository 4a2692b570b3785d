# Tall features: blocks up to 12-15 cm, above what a wheel can climb.
name: high
max_block_height: [0.12, 0.15]
min_block_distance: [0.3, 1.0]
