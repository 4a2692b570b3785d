# No blocks: the floor only.
name: flat
max_block_height: [0.0, 0.0]
