# Proportional prioritized replay (Schaul et al.), beta annealed to 1.
capacity: 15000
alpha: 0.6
beta_start: 0.4
epsilon: 0.001
