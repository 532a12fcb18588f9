hydra:
  run:
    dir: docs/calibration_full/bayes
  sweep:
    dir: multirun/${fjfsim_run_folder:}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 2
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
      stamped:
        format: '[%(asctime)s][%(levelname)s] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: stamped
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - file
    disable_existing_loggers: false
  env: {}
  mode: RUN
  searchpath: []
  callbacks:
    fjfsim:
      _target_: fjfsim.cli.JobReport
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.run.dir=docs/calibration_full/bayes
    - hydra.mode=RUN
    task:
    - task=calibrate
    - calibration=bayes
    - calibration/fidelities=repose_small_full
    - +scene=repose
    - calibration.simulator=scene
    - calibration.store=/work/scratch/s43/store.sqlite
    - calibration.n_jobs=2
    - calibration.material_dir=null
    - calibration.material_name=material
    - calibration.tolerance=2.75
    - scene.fill=place
    - calibration.factors.B.low=1.0e5
    - timestep.rayleigh_fraction=0.25
  job:
    name: cli
    chdir: false
    override_dirname: +scene=repose,calibration.factors.B.low=1.0e5,calibration.material_dir=null,calibration.material_name=material,calibration.n_jobs=2,calibration.simulator=scene,calibration.store=/work/scratch/s43/store.sqlite,calibration.tolerance=2.75,calibration/fidelities=repose_small_full,calibration=bayes,scene.fill=place,task=calibrate,timestep.rayleigh_fraction=0.25
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/wt_cal
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: fjfsim.configs
      schema: pkg
      provider: main
    - path: fjfsim_extensions.configs
      schema: pkg
      provider: fjfsim-fjfsim_extensions
    - path: fjfsim_scenes.configs
      schema: pkg
      provider: fjfsim-fjfsim_scenes
    - path: /root/.config/fjfsim
      schema: fjfsim-user
      provider: fjfsim-user
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/wt_cal/docs/calibration_full/bayes
    choices:
      scene: repose
      sizes@scene.sizes: assumed
      task: calibrate
      calibration: bayes
      calibration/shared@calibration: common
      calibration/fidelities: repose_small_full
      calibration/factors: table2
      material: paper_calibrated
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: local
      hydra/output: default
  verbose: false
