# SYNTHETIC demonstration dataset -- not measurements. Made by tools/make_demo_dataset.py --bulk --lab-size
# --hidden kinetic_friction=0.8 --noise-seed 2026 --replicates 3 --truth-seed 1000; rerun it to reproduce this
# file. Hidden effect: kinetic_friction with kinetic_ratio = 0.8 (neutral 1) (also under hidden_effect, which
# the diagnosis never reads: the reader drops it).
dataset: demo_bulk_lab
synthetic: true
description: 'Demonstration dataset for `fjfsim task=diagnose data=demo_bulk_lab`. NOT MEASURED DATA. Hidden effect:
  kinetic_friction with kinetic_ratio = 0.8 (neutral 1). Conditions: a 400-fruit repose heap and the default 300-fruit
  guide groove at 15-35 deg (fjfsim.diagnosis.synthetic.LAB_BULK_CONDITIONS).'
provenance: 'SYNTHETIC, made by tools/make_demo_dataset.py --bulk --lab-size --hidden kinetic_friction=0.8 --noise-seed
  2026 --replicates 3 --truth-seed 1000: simulated with material paper_calibrated and the hidden change(s) kinetic_friction
  with kinetic_ratio = 0.8 (neutral 1); each of a condition''s n repeats one simulation (its own seed) plus noise
  drawn from N(0, sd^2) (seeded), as a lab tests n heaps, sample mean and SD written'
measurements:
- name: repose_angle
  scene: repose
  conditions:
    n_particles: 400
    cylinder_inner_diameter_m: 0.16
    cylinder_height_m: 0.6
    disc_diameter_m: 0.3
  observable: angle_of_repose_deg
  mean: 21.5557
  sd: 2.394
  n: 3
- name: repose_height
  scene: repose
  conditions:
    n_particles: 400
    cylinder_inner_diameter_m: 0.16
    cylinder_height_m: 0.6
    disc_diameter_m: 0.3
  observable: heap_height_m
  mean: 0.0728879
  sd: 0.00893
  n: 3
- name: groove_15deg
  scene: groove
  conditions:
    incline_deg: 15.0
  observable: mass_flow_rate_kg_s
  mean: 0.569593
  sd: 0.01509
  n: 3
- name: groove_20deg
  scene: groove
  conditions:
    incline_deg: 20.0
  observable: mass_flow_rate_kg_s
  mean: 1.3676
  sd: 0.05027
  n: 3
- name: groove_25deg
  scene: groove
  conditions:
    incline_deg: 25.0
  observable: mass_flow_rate_kg_s
  mean: 2.14573
  sd: 0.07077
  n: 3
- name: groove_30deg
  scene: groove
  conditions:
    incline_deg: 30.0
  observable: mass_flow_rate_kg_s
  mean: 3.17317
  sd: 0.1216
  n: 3
- name: groove_35deg
  scene: groove
  conditions:
    incline_deg: 35.0
  observable: mass_flow_rate_kg_s
  mean: 3.84087
  sd: 0.1991
  n: 3
hidden_effect:
  kinetic_friction: 0.8
