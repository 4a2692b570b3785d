# The authors' physics: 20 steps of 1/240 s per control step, default solver iterations.
# Used to check that the default (coarser, faster) physics gives the same results.
defaults:
  - default
  - _self_
physics_substeps: 20
solver_iterations: 50
