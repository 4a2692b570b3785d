# Join a running Ray cluster (ray start --head ...) and use its CPUs.
address: auto
num_cpus: null
num_actors: null
max_restarts: -1
node_ip_address: null
