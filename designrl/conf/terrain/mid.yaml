# Blocks up to 7-10 cm: about a wheel radius.
name: mid
max_block_height: [0.07, 0.10]
min_block_distance: [0.3, 1.0]
