# Sobol indices of the uncertain inputs (docs/MODEL.md section 7): which uncertainty
# matters?  First-order and total indices of pi_imp and pi_elec, with 95% intervals over
# replicates of scrambled Sobol nets, at one design per case: by default the case's robust
# optimum, from the main job's cube in results/ (run `python -m pipeline` first),
# or as given in `designs`.
defaults:
  - sobol_schema  # the kind's keys and types (pipeline/studies/sobol/conf.py)
  - /paper@_here_: study  # the paper's grid, cases, bound and fixed values (conf/paper/study.yaml)
  - _self_

name: sobol
kind: sobol
uncertain: {}   # {field: {law, cov}}: laws every case has as well
select: [ki_ci, all_01, kh1_04]  # the cases with an uncertain input
designs: {}     # case: [k_h1/m_h, g]; a case left out takes its optimum from the main job
# the cube whose answers give the designs left out; null: the newest cube in results/ that
# answers the same question (constraint, laws, solver, model, fixed parameters), which is the
# main job's; a cube that answers another one is refused naming both (action=list: which is which)
optimum_from: null
samples: 512    # per column: 16 replicates of 32 points
points: 32      # the points of a replicate's net, a power of 2
sampling: rqmc  # (the intervals are over replicates: rqmc only)
seed: 20100
chunks: {case: 1, column: 1, sample: 512}  # one chunk = one task
