# SYNTHETIC demonstration dataset -- not measurements. Made by tools/make_demo_dataset.py --hidden
# cohesion=2000 --noise-seed 2026; rerun it to reproduce this file. Hidden effect: cohesion with
# energy_density = 2000 J/m^3 (neutral 0) (also under hidden_effect, which the diagnosis never reads: the
# reader drops it).
dataset: demo_synthetic
synthetic: true
description: 'Demonstration dataset for `fjfsim task=diagnose data=demo_synthetic`. NOT MEASURED DATA. Hidden effect:
  cohesion with energy_density = 2000 J/m^3 (neutral 0). Conditions: single-particle impacts, a sliding clump on
  an incline and a rolling sphere (fjfsim.diagnosis.synthetic.DEMO_CONDITIONS).'
provenance: 'SYNTHETIC, made by tools/make_demo_dataset.py --hidden cohesion=2000 --noise-seed 2026: simulated with
  material paper_calibrated and the hidden change(s) cohesion with energy_density = 2000 J/m^3 (neutral 0); each
  condition''s value drawn n times from N(simulated, sd^2) (seeded), sample mean and SD written'
measurements:
- name: impact_0.1m_s
  scene: impact
  conditions:
    target: wall
    impact_speed_m_s: 0.1
  observable: restitution_measured
  mean: 0.336797
  sd: 0.0175
  n: 10
- name: impact_0.3m_s
  scene: impact
  conditions:
    target: wall
    impact_speed_m_s: 0.3
  observable: restitution_measured
  mean: 0.341686
  sd: 0.0125
  n: 10
- name: impact_1m_s
  scene: impact
  conditions:
    target: wall
    impact_speed_m_s: 1.0
  observable: restitution_measured
  mean: 0.349506
  sd: 0.01886
  n: 10
- name: impact_2m_s
  scene: impact
  conditions:
    target: wall
    impact_speed_m_s: 2.0
  observable: restitution_measured
  mean: 0.351587
  sd: 0.01812
  n: 10
- name: impact_4m_s
  scene: impact
  conditions:
    target: wall
    impact_speed_m_s: 4.0
  observable: restitution_measured
  mean: 0.364828
  sd: 0.02876
  n: 10
- name: incline_20deg
  scene: incline
  conditions:
    incline_deg: 20.0
    duration_s: 0.5
  observable: acceleration_m_s2
  mean: 0.342428
  sd: 0.08259
  n: 10
- name: incline_25deg
  scene: incline
  conditions:
    incline_deg: 25.0
    duration_s: 0.5
  observable: acceleration_m_s2
  mean: 1.15455
  sd: 0.08492
  n: 10
- name: incline_30deg
  scene: incline
  conditions:
    incline_deg: 30.0
    duration_s: 0.5
  observable: acceleration_m_s2
  mean: 2.10636
  sd: 0.1175
  n: 10
- name: roll_from_rest_3deg
  scene: roll
  conditions:
    incline_deg: 3.0
    initial_speed_m_s: 0.0
    duration_s: 0.6
  observable: distance_m
  mean: 0.0186464
  sd: 0.002523
  n: 10
- name: roll_from_rest_4.5deg
  scene: roll
  conditions:
    incline_deg: 4.5
    initial_speed_m_s: 0.0
    duration_s: 0.6
  observable: distance_m
  mean: 0.0502736
  sd: 0.003687
  n: 10
- name: roll_level_0.5m_s
  scene: roll
  conditions:
    incline_deg: 0.0
    initial_speed_m_s: 0.5
    duration_s: 2.0
  observable: distance_m
  mean: 0.480747
  sd: 0.01426
  n: 10
hidden_effect:
  cohesion: 2000.0
