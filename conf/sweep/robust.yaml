# The paper's robust design optimisation (docs/MODEL.md sections 7 and 8): maximise E{pi_imp}
# subject to E{pi_elec} <= c_elec over 13 x 20 designs, 100 Monte Carlo samples per design,
# for four uncertainty cases (the deterministic one needs a single sample per design).
defaults:
  - robust_schema  # the kind's keys and types (pipeline/config.py)
  - _self_

name: robust
kind: robust
stiffness_ratio: [703, 826, 957, 1100, 1250, 1410, 1580, 1760, 1950, 2360, 2810, 3300, 3830]  # k_h1/m_h, rad^2/s^2
gap: [0.0, 0.002, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.010, 0.011, 0.012, 0.013, 0.014,
      0.016, 0.018, 0.020, 0.024, 0.028, 0.033, 0.038]  # g, m
cases:  # name: {field: {law, cov}}: the paper's four, of Gamma K_i, C_i and K_h1 (MODEL.md section 7)
  deterministic: {}
  ki_ci: {k_i: {cov: 0.1}, c_i: {cov: 0.1}}
  all_01: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.1}}   # the paper's all_0.1
  kh1_04: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.4}}   # the paper's kh1_0.4
uncertain: {}  # {field: {law, cov}}: laws every case has as well (a case's own win)
select: null  # the cases computed, in order (null: every case above)
samples: 100
seed: 20100                   # root of every sample's SeedSequence, keyed by (case, variable, sample)
common_random_numbers: true   # sample s uses the same standardised draws at every design
sampling: rqmc                # rqmc: replicates of scrambled Sobol nets; mc: plain draws (the paper's)
points: 4                     # rqmc: points per replicate, a power of 2 (samples: whole replicates)
c_elec: 6.0                   # W, the bound on E{pi_elec}
fixed: {m_c: 0.3, m_h: 0.5, eccentricity: 0.01}  # section 7's masses and Delta
chunks: {case: 1, stiffness_ratio: 1, gap: 5, sample: 100}  # one chunk = one task
