# Q-network (paper Fig. 4) and its optimisation: double DQN, no discount, Huber loss.
conv_channels: [8, 16]
kernel_size: 3
hidden_sizes: [128, 128]
global_pool: false       # true: the last convolution's channels also pooled over the grid (max, mean)
heads: 5                 # an ensemble: estimates with a standard deviation (bench curve: it ties one head on quality)
lr: 0.001
batch_size: 128
updates_per_episode: 1
target_update_interval: 100
weight_average: 0.0      # > 0: the trained network is this EMA decay's average of the online weights
double_q: true
terminal_loss: huber     # or squared: the last step regresses on the mean distance
exploration: boltzmann   # or thompson (one random head per episode; needs heads >= 2)
# Boltzmann exploration, lowered over training (the authors: 10 -> 2).
temperature_start: 10.0
temperature_end: 2.0
temperature_decay_fraction: 0.8
