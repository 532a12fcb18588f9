# SYNTHETIC demonstration dataset -- not measurements. Made by tools/make_demo_dataset.py --bulk --hidden
# kinetic_friction=0.8 --noise-seed 2026 --replicates 3 --truth-seed 1000; rerun it to reproduce this file.
# Hidden effect: kinetic_friction with kinetic_ratio = 0.8 (neutral 1) (also under hidden_effect, which the
# diagnosis never reads: the reader drops it).
dataset: demo_bulk
synthetic: true
description: 'Demonstration dataset for `fjfsim task=diagnose data=demo_bulk`. NOT MEASURED DATA. Hidden effect:
  kinetic_friction with kinetic_ratio = 0.8 (neutral 1). Conditions: a small repose heap and a small guide groove
  (fjfsim.diagnosis.synthetic.BULK_CONDITIONS).'
provenance: 'SYNTHETIC, made by tools/make_demo_dataset.py --bulk --hidden kinetic_friction=0.8 --noise-seed 2026
  --replicates 3 --truth-seed 1000: simulated with material paper_calibrated and the hidden change(s) kinetic_friction
  with kinetic_ratio = 0.8 (neutral 1); each condition''s value drawn n times from N(simulated, sd^2) (seeded),
  sample mean and SD written'
measurements:
- name: repose_angle
  scene: repose
  conditions:
    n_particles: 300
    cylinder_inner_diameter_m: 0.16
    cylinder_height_m: 0.6
    disc_diameter_m: 0.3
  observable: angle_of_repose_deg
  mean: 18.8606
  sd: 1.603
  n: 3
- name: repose_height
  scene: repose
  conditions:
    n_particles: 300
    cylinder_inner_diameter_m: 0.16
    cylinder_height_m: 0.6
    disc_diameter_m: 0.3
  observable: heap_height_m
  mean: 0.0702746
  sd: 0.002887
  n: 3
- name: groove_15deg
  scene: groove
  conditions:
    n_particles: 100
    chute_length_m: 0.6
    reservoir_length_m: 0.2
    incline_deg: 15.0
  observable: mass_flow_rate_kg_s
  mean: 0.448307
  sd: 0.007734
  n: 3
- name: groove_25deg
  scene: groove
  conditions:
    n_particles: 100
    chute_length_m: 0.6
    reservoir_length_m: 0.2
    incline_deg: 25.0
  observable: mass_flow_rate_kg_s
  mean: 1.19006
  sd: 0.02912
  n: 3
- name: groove_35deg
  scene: groove
  conditions:
    n_particles: 100
    chute_length_m: 0.6
    reservoir_length_m: 0.2
    incline_deg: 35.0
  observable: mass_flow_rate_kg_s
  mean: 1.98255
  sd: 0.01353
  n: 3
hidden_effect:
  kinetic_friction: 0.8
