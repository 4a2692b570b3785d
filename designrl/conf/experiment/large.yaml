# @package _global_
# The 1296-design space (four modules, sides independent): where simulating every design on
# a new terrain costs minutes and the selector's zero simulations matter (issue: design
# spaces where amortized selection matters). Six decisions per episode; the budget is
# 15000 episodes, the authors' 12-design budget, with replay holding all their transitions.
experiment_name: large
defaults:
  - override /design_space: wheel_leg_asymmetric
  - override /evaluation: large
train:
  episodes: 15000
  checkpoint_interval: 500
  eval_interval: 1000
replay:
  capacity: 90000
