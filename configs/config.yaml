# fjfsim primary config. Choose a scene with +scene=<name> (e.g. +scene=repose).
defaults:
  - material: paper_calibrated
  - task: simulate
  - _self_

seed: 0            # controls every random choice of a run
device: cpu        # or cuda / cuda:0 where a GPU is present

timestep:
  rayleigh_fraction: 0.22   # dt = fraction x Rayleigh time step of the smallest sphere (paper: 22 %)

solver:
  skin_fraction: 0.25       # Verlet skin as a fraction of the largest sphere radius
  parallel_contact_damping: true
  max_speed_m_s: 50.0       # a particle faster than this stops the run as blown up

output:
  rerun: true               # write run.rrd
  log_interval_s: 0.05      # simulated seconds between recorded frames
  final_state: true         # write final_state.npz
  progress_interval_s: 5.0  # wall seconds between progress lines (0: off)

hydra:
  run:
    dir: outputs/${hydra:runtime.choices.task}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra:runtime.choices.task}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}
  job:
    chdir: false
