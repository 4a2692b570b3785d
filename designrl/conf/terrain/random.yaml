# The training distribution: any maximum block height from flat to high.
name: random
max_block_height: [0.0, 0.15]
min_block_distance: [0.3, 1.0]
