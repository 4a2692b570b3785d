# Uniform replay, as the authors' code (alpha = 0 gives equal priorities and unit weights).
capacity: 15000
alpha: 0.0
beta_start: 0.0
epsilon: 0.001
