# @package hydra.launcher
# Ray through hydra-ray-launcher (pip install "fjfsim[ray]"), on a running Ray cluster (`ray start --head` first):
#   fjfsim -m hydra/launcher=ray +scene=groove scene.incline_deg=15,20,25,30,35
defaults:
  - ray
ray:
  init:
    address: auto
  remote:
    num_cpus: 1
