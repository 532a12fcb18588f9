# Fruit size distribution of every scene that makes fruit (repose, groove, and any third-party fruit scene whose
# config has `defaults: [/sizes@sizes: assumed, _self_]`). SI units.
# ASSUMPTION, not measured data: the paper's measured distribution (its Figure 1) is not in its text (ERRATA item 8).
# Length and width are each normal, truncated at truncate_sd SDs; a sampled width above its length is swapped.
# Each fruit is the jujube spheroid of its length and width built from n_spheres spheres on its long axis
# (docs/physics.md), or, with mesh_file, the clump fitted to that scan scaled to the sampled length.
#   one value:        fjfsim +scene=repose scene.sizes.length_mean_m=0.032
#   another option:   fjfsim +scene=repose sizes@scene.sizes=<name>   (sizes/<name>.yaml, e.g. in ~/.config/fjfsim/)
length_mean_m: 0.030
length_sd_m: 0.002
width_mean_m: 0.022
width_sd_m: 0.0015
truncate_sd: 2.0
n_spheres: 5          # sphere elements per fruit (on its long axis)
mesh_file: null       # a closed STL/OBJ scan of a fruit [m]: each fruit is its fitted clump scaled to its length
