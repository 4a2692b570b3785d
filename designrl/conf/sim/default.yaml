# 150 control steps of 1/12 s (12.5 s of simulated time), as the paper.
control_steps: 150
control_dt: 0.08333333333333333
physics_substeps: 10
solver_iterations: 10
settle_steps: 6
collision: boxes
trials: 3
