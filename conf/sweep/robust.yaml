# The paper's robust design optimisation (docs/MODEL.md sections 7 and 8): maximise E{pi_imp}
# subject to E{pi_elec} <= c_elec over 13 x 20 designs, 100 Monte Carlo samples per design,
# for four uncertainty cases (the deterministic one needs a single sample per design).
defaults:
  - robust_schema  # the kind's keys and types (pipeline/studies/grid/conf.py)
  - /paper@_here_: study  # the paper's grid, cases, bound and fixed values (conf/paper/study.yaml)
  - _self_

name: robust
kind: robust
uncertain: {}  # {field: {law, cov}}: laws every case has as well (a case's own win)
select: null  # the cases computed, in order (null: every case above)
samples: 100
seed: 20100                   # root of every sample's SeedSequence, keyed by (case, variable, sample)
common_random_numbers: true   # sample s uses the same standardised draws at every design
sampling: rqmc                # rqmc: replicates of scrambled Sobol nets; mc: plain draws (the paper's)
points: 4                     # rqmc: points per replicate, a power of 2 (samples: whole replicates)
chunks: {case: 1, stiffness_ratio: 1, gap: 5, sample: 100}  # one chunk = one task
