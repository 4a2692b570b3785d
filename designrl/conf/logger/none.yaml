# No tracking: metrics go nowhere, checkpoints still go to train.checkpoint_dir.
name: none
tracking_uri: null
experiment_name: designrl
retry_s: 120.0
