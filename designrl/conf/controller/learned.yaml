# The learned shared controller: the scripted gait with learned per-module reflexes
# (designrl.sim.modular_policy), trained by `designrl train-controller`. checkpoint: a policy
# file; null drives with the one shipped with designrl.
name: learned
checkpoint: null
