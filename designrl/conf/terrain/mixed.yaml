# The training distribution with the ground of real terrain: random's block courses, half
# of them on a landform (hills, a ramp, steps or roughness; relief 0.05-0.5 m). Measured
# against `random` on real elevation patches by `designrl bench real`.
name: mixed
max_block_height: [0.0, 0.15]
min_block_distance: [0.3, 1.0]
landform:
  share: 0.5
