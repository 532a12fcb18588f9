material:
  fjf:
    density: 807.87
    poisson: 0.248
    shear_modulus: 465000.0
  steel:
    density: 7850.0
    poisson: 0.3
    shear_modulus: 79400000000.0
  fjf_fjf:
    restitution: 0.25
    static_friction: 0.48
    rolling_friction: 0.045
  fjf_steel:
    restitution: 0.35
    static_friction: 0.309
    rolling_friction: 0.035
  pu_belt:
    density: 1200.0
    poisson: 0.45
    shear_modulus: 10000000.0
  rubber:
    density: 1100.0
    poisson: 0.47
    shear_modulus: 1000000.0
  fjf_pu_belt:
    restitution: 0.3
    static_friction: 0.5
    rolling_friction: 0.04
  fjf_rubber:
    restitution: 0.2
    static_friction: 0.8
    rolling_friction: 0.06
calibration:
  factors:
    A:
      path: fjf.poisson
      low: 0.2
      high: 0.49
      center: 0.35
    B:
      path: fjf.shear_modulus
      low: 100000.0
      high: 900000.0
    C:
      path: fjf_fjf.restitution
      low: 0.1
      high: 0.4
    D:
      path: fjf_fjf.static_friction
      low: 0.3
      high: 0.9
    E:
      path: fjf_fjf.rolling_friction
      low: 0.03
      high: 0.06
    F:
      path: fjf_steel.restitution
      low: 0.2
      high: 0.5
    G:
      path: fjf_steel.static_friction
      low: 0.3
      high: 0.7
    H:
      path: fjf_steel.rolling_friction
      low: 0.02
      high: 0.05
  fidelities:
    full:
      scene: {}
      cost: 1.0
  data: paper
  measurement: null
  tolerance: 2.75
  confidence: 0.9
  verification_seeds: 5
  seed_sd: null
  run_anyway: false
  use: null
  store: /work/scratch/s43/store.sqlite
  retry_failed: false
  n_jobs: 2
  executor: local
  executor_options: {}
  simulator: scene
  material_dir: null
  name: paper
  material_name: material
  settings:
    n_dummy: 3
    n_center_screening: 1
    screening_replicates: 1
    alpha: 0.05
    min_factors: 2
    max_factors: 3
    ascent_step: 0.25
    ascent_steps: 4
    ccd_alpha: rotatable
    ccd_center: 6
    ccd_replicates: 1
    reduce_model: true
task:
  name: calibrate
seed: 0
device: cpu
timestep:
  rayleigh_fraction: 0.25
  allow_unstable: false
solver:
  skin_fraction: 0.25
  parallel_contact_damping: true
  damping_rate_limit: 1.0
  max_speed_m_s: 50.0
  max_overlap_fraction: 0.5
run:
  max_steps: 10000000
output:
  rerun: true
  log_interval_s: 0.05
  final_state: true
  progress_interval_s: 5.0
  checkpoint_interval_s: null
  vtk_interval_s: null
init:
  checkpoint: null
scene:
  sizes:
    length_mean_m: 0.03
    length_sd_m: 0.002
    width_mean_m: 0.022
    width_sd_m: 0.0015
    truncate_sd: 2.0
    n_spheres: 5
    mesh_file: null
  name: repose
  wall_material: steel
  n_particles: 2000
  generation_rate_per_s: 1000.0
  disc_diameter_m: 0.45
  cylinder_inner_diameter_m: 0.25
  cylinder_height_m: 0.85
  cylinder_segments: 48
  fill: place
  fill_region_height_m: 0.2
  place_rate_per_s: 500.0
  place_clearance_m: 0.001
  packing_fraction: 0.55
  lift_speed_m_s: 0.02
  lift_clearance_m: 0.01
  settle_ke_per_fruit_j: 2.0e-06
  min_settle_s: 0.2
  max_fill_settle_s: 3.0
  max_final_settle_s: 8.0
  removal_depth_m: 0.02
  update_interval_s: 0.005
  views: 36
  crest_fraction: 0.2
  toe_fraction: 0.2
  pixel_size_m: null
  allow_unmeasurable: false
