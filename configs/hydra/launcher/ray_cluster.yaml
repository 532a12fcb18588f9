# @package hydra.launcher
# Ray through hydra-ray-launcher (pip install "fjfsim[ray]"), on a running Ray cluster (`ray start --head` first):
#   fjfsim -m hydra/launcher=ray_cluster +scene=groove scene.incline_deg=15,20,25,30,35
# Not named ray.yaml: that name is the plugin's own config, which this one extends (a file of the same name
# would shadow it and extend itself).
defaults:
  - ray
ray:
  init:
    address: auto
  remote:
    num_cpus: 1
