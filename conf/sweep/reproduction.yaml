# The paper reproduced one cause at a time (docs/PAPER.md): its sensitivity sweep and its
# robust study under each model variant (docs/MODEL.md section 3), the paper's RK4 scheme
# beside the event method, and every number the paper publishes measured on the finished
# cubes.  It writes reproduction.md with its figures into report_dir (null:
# RESULTS/reproduction/) and RESULTS/reproduction.json, from which the main job's report
# takes its "beside the paper" explanations.  action=report rewrites them from the stores
# already there, running nothing.
#   python -m pipeline sweep=reproduction                       # everything (about 20 min on 2 cores)
#   python -m pipeline sweep=reproduction sweep.rk4=false       # the event method only
#   python -m pipeline sweep=reproduction 'sweep.variants=[corrected,printed_rail]'
#   python -m pipeline sweep=reproduction 'sweep.overrides=["solver.T=5"]'
#   python -m pipeline sweep=reproduction 'sweep.study_overrides.robust=["sweep.samples=20"]'
defaults:
  - reproduction_schema  # the kind's keys and types (pipeline/studies/grid/reproduction/conf.py)
  - /paper@_here_: grid  # the paper's design grid (conf/paper/grid.yaml)
  - _self_

name: reproduction
kind: reproduction
# variants: every one by default: corrected, printed_rail, printed_velocity, both_printed,
# position, barrier_force, paper_printed (docs/MODEL.md section 3)
rk4: true
results: results  # the studies' stores and reproduction.json
overrides: []  # KEY=VALUE for every study (the model's and the solver's keys)
study_overrides: {sensitivity: [], robust: []}  # [KEY=VALUE]: one study's own
