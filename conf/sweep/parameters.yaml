# The paper's "sensitivity" sweep, a parameter study (docs/MODEL.md section 8): 10 x 10 x
# 10 x 20 = 20,000 deterministic runs over m_c/m_h, k_h1/m_h, g and Delta, with m_h =
# 0.5 kg.  `sweep=sensitivity` is the same study under the paper's name; the sensitivity
# indices of the uncertain inputs are sweep=sobol's.
defaults:
  - sensitivity_schema  # the kind's keys and types (pipeline/studies/grid/conf.py)
  - _self_

name: parameters
kind: sensitivity  # the kind of study (its cube's format), whichever name
mass_ratio: [0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0, 1.3, 1.6, 2.0]              # m_c/m_h
stiffness_ratio: [657, 957, 1250, 1580, 1950, 2360, 2810, 3300, 3830, 4410]  # rad^2/s^2
gap: [0.0, 0.002, 0.004, 0.006, 0.008, 0.010, 0.011, 0.013, 0.016, 0.020]    # m
eccentricity: {start: 0.003, stop: 0.013, num: 20}                           # Delta, m
fixed: {m_h: 0.5}
chunks: {mass_ratio: 1, stiffness_ratio: 2, gap: 10, eccentricity: 20}
