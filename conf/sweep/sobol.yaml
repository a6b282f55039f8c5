# Sobol indices of the uncertain inputs (docs/MODEL.md section 7): which uncertainty
# matters?  First-order and total indices of pi_imp and pi_elec, with 95% intervals over
# replicates of scrambled Sobol nets, at one design per case: by default the case's robust
# optimum, from the main job's adaptive cube in results/ (run `python -m pipeline` first),
# or as given in `designs`.
defaults:
  - sobol_schema  # the kind's keys and types (pipeline/config.py)
  - _self_

name: sobol
kind: sobol
stiffness_ratio: [703, 826, 957, 1100, 1250, 1410, 1580, 1760, 1950, 2360, 2810, 3300, 3830]  # k_h1/m_h, rad^2/s^2
gap: [0.0, 0.002, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.010, 0.011, 0.012, 0.013, 0.014,
      0.016, 0.018, 0.020, 0.024, 0.028, 0.033, 0.038]  # g, m: the designs' space
cases:  # name: {field: {law, cov}}: the paper's, as in sweep=robust (MODEL.md section 7)
  deterministic: {}
  ki_ci: {k_i: {cov: 0.1}, c_i: {cov: 0.1}}
  all_01: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.1}}   # the paper's all_0.1
  kh1_04: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.4}}   # the paper's kh1_0.4
uncertain: {}   # {field: {law, cov}}: laws every case has as well
select: [ki_ci, all_01, kh1_04]  # the cases with an uncertain input
designs: {}     # case: [k_h1/m_h, g]; a case left out takes its optimum from the main job
optimum_from: null  # an adaptive cube to take the optima from (null: results/adaptive-*.zarr)
samples: 512    # per column: 16 replicates of 32 points
points: 32      # the points of a replicate's net, a power of 2
sampling: rqmc  # (the intervals are over replicates: rqmc only)
seed: 20100
c_elec: 6.0     # W (the report's)
fixed: {m_c: 0.3, m_h: 0.5, eccentricity: 0.01}  # section 7's masses and Delta
chunks: {case: 1, column: 1, sample: 512}  # one chunk = one task
