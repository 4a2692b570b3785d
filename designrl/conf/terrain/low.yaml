# Near-flat: blocks up to 3-5 cm.
name: low
max_block_height: [0.03, 0.05]
min_block_distance: [0.3, 1.0]
