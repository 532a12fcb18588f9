# Two fidelities of the repose heap, cheapest first; the last is the one calibrated and verified at.
# small: the 300-fruit heap of docs/calibration.md ("small heap": 160 mm cylinder, 600 mm tall, 300 mm disc, the
#   paper's 20 mm/s lift): seed-to-seed SD about 2 deg, to screen the factors and shape the response.
# full: the scene as configured (the paper's 2000 fruit, 450 mm disc).
# cost: wall time relative to the full heap. ASSUMED 0.15 from the README's wall times (400 fruit 62 s, 2000 fruit
#   6 min 51 s on the 2-core reference machine); measure it on yours and override calibration.fidelities.small.cost.
small:
  scene: {n_particles: 300, cylinder_inner_diameter_m: 0.16, cylinder_height_m: 0.6, disc_diameter_m: 0.3}
  cost: 0.15
full: {scene: {}, cost: 1.0}
