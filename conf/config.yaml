# Root config of every designrl command. Each group below is one concern; its schema is the
# dataclass of the same name in designrl/config.py, so unknown keys and wrong types fail early.
defaults:
  - app_schema
  - design_space: symmetric
  - robot: hebi
  - terrain: mid
  - sim: default
  - controller: scripted
  - _self_

design: lwl        # simulate: module letters front to back
output: table      # table | json
seed: 0            # seed of the trials' initial-state perturbations
trials: null       # trials per design; null takes sim.trials
plot: null         # rank: also write a PNG of the ranking and the height map to this path
