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
cases: [deterministic, ki_ci, all_0.1, kh1_0.4]
case_table:  # coefficients of variation of the Gamma variables K_i, C_i, K_h1
  deterministic: {delta_ki: 0.0, delta_ci: 0.0, delta_kh1: 0.0}
  ki_ci: {delta_ki: 0.1, delta_ci: 0.1, delta_kh1: 0.0}
  all_0.1: {delta_ki: 0.1, delta_ci: 0.1, delta_kh1: 0.1}
  kh1_0.4: {delta_ki: 0.1, delta_ci: 0.1, delta_kh1: 0.4}
samples: 100
seed: 20100                   # root of every sample's SeedSequence, keyed by (case, variable, sample)
common_random_numbers: true   # sample s uses the same standardised draws at every design
sampling: rqmc                # rqmc: replicates of scrambled Sobol nets; mc: plain draws (the paper's)
points: 4                     # rqmc: points per replicate, a power of 2 (samples: whole replicates)
c_elec: 6.0                   # W, the bound on E{pi_elec}
fixed: {m_c: 0.3, m_h: 0.5, eccentricity: 0.01}  # section 7's masses and Delta
chunks: {case: 1, stiffness_ratio: 1, gap: 5, sample: 100}  # one chunk = one task
