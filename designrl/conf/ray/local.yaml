# Embedded Ray runtime sized to this machine: the 2-core laptop mode.
address: null
num_cpus: null
num_actors: null
max_restarts: -1
node_ip_address: null
