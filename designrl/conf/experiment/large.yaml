# @package _global_
# The 1296-design space (four modules, sides independent): where simulating every design on
# a new terrain costs minutes and the selector's zero simulations matter (issue: design
# spaces where amortized selection matters). Six decisions per episode; the budget is
# 6000 episodes (twice the 12-design default), which trains on 2 cores within about an hour
# (the wall time is in docs/benchmarks-and-results.md); replay holds all their transitions.
experiment_name: large
defaults:
  - override /design_space: wheel_leg_asymmetric
  - override /evaluation: large
train:
  episodes: 6000
  checkpoint_interval: 500
  eval_interval: 1000
  # 144 designs per course make a calibration course cost about a core-minute here: 8,
  # as this space was measured (the default's 32 were measured on the 12-design space).
  calibration_terrains: 8
replay:
  capacity: 36000
