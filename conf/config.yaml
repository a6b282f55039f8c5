# The pipeline's configuration: one option per group below, and any key overridable.
#   python -m pipeline                      # the adaptive study, each case decided (sweep=adaptive)
#   python -m pipeline sweep=robust         # the paper's 13 x 20 grid study (RQMC draws)
#   python -m pipeline sweep=robust sweep.sampling=mc  # ... with the paper's plain draws
#   python -m pipeline sweep=sensitivity    # the 20,000-run sensitivity sweep
#   python -m pipeline sweep=smoke          # a first result in seconds
#   python -m pipeline sweep.samples=50 solver.T=5 cluster.n_workers=2 store=results/r.zarr
defaults:
  - schema          # types and known keys (pipeline/config/): a typo fails here
  - sweep: adaptive # adaptive | robust | sensitivity | sobol | smoke | reproduction  (conf/sweep/)
  - solver: event   # event | paper_rk4              (conf/solver/)
  - cluster: local  # local | address | slurm        (conf/cluster/)
  - model: corrected  # corrected | paper_printed   (conf/model/): the model's switches
  - _self_

store: null       # a path or an fsspec URL; null -> results/<sweep>-<config hash>.zarr
overwrite: false  # true: replace the cube at `store` (only a cube this pipeline made)
progress: true    # a progress bar on the terminal
action: run       # run | report | export | list (action=report store=PATH report_dir=DIR; action=export store=PATH format=csv; action=list [store=DIR]: which cube is which)
report: true      # write DIR/report.md with tables and figures at the end of a run
report_dir: null  # null -> <store>-report/ next to the store
format: csv       # action=export: csv | parquet (one row per run, docs/API.md)
export_path: null # action=export: null -> <store>.<format> beside the store
