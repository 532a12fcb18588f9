# Keys every calibration strategy shares (merged into calibration/<strategy>.yaml).
use: null                 # factor labels to calibrate, e.g. [A, D, G]; null: every factor of the table
verification_seeds: 5     # seeds of the verification runs at the optimum
store: outputs/fjfsim_results.sqlite   # SQLite result store shared by runs and strategies; null: none
retry_failed: false       # rerun simulations the store holds as failed
n_jobs: 2                 # simulations at once on local cores (1: in this process)
# executor: how design points run. "local": a process pool of n_jobs workers. For a cluster, "submitit"
# sends each simulation to SLURM (the library behind hydra-submitit-launcher; options go to
# AutoExecutor.update_parameters, e.g. {slurm_partition: gpu, gpus_per_node: 1, timeout_min: 60}), and
# "ray" runs each as a Ray task (ray.init(address); options to ray.remote, e.g. {num_gpus: 1}).
executor: local
executor_options: {}
simulator: scene          # scene: DEM runs via fjfsim.runner.run_scene; synthetic: a cheap response surface (demo)
# Also write the calibrated material here. "user": the material/ folder of the user config folder
# ($FJFSIM_CONFIG_DIR, else $XDG_CONFIG_HOME/fjfsim or ~/.config/fjfsim), which is on fjfsim's config search path, so that
# material=<material_name> selects it; a path: that folder (use it with --config-dir <its parent>); null: only the run dir.
material_dir: user
