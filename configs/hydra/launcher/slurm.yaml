# @package hydra.launcher
# SLURM through hydra-submitit-launcher (pip install "fjfsim[slurm]"):
#   fjfsim -m hydra/launcher=slurm +scene=groove scene.incline_deg=15,20,25,30,35
# One task per simulation, one CPU each (Warp CPU kernels are single-threaded); use gpus_per_node: 1 with device=cuda.
defaults:
  - submitit_slurm
timeout_min: 120
cpus_per_task: 1
tasks_per_node: 1
mem_gb: 4
nodes: 1
partition: null
array_parallelism: 64
