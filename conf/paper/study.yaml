# The paper's design study (docs/MODEL.md sections 7 and 8), written once: its 13 x 20 grid,
# its four uncertainty cases, its bound on the electric power and its fixed masses and
# eccentricity.  sweep=robust, sweep=adaptive and sweep=sobol take these values (each
# sweep's defaults list `/paper@_here_: study`) and add or override their own.
stiffness_ratio: [703, 826, 957, 1100, 1250, 1410, 1580, 1760, 1950, 2360, 2810, 3300, 3830]  # k_h1/m_h, rad^2/s^2
gap: [0.0, 0.002, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.010, 0.011, 0.012, 0.013, 0.014,
      0.016, 0.018, 0.020, 0.024, 0.028, 0.033, 0.038]  # g, m
cases:  # name: {field: {law, cov}}: the paper's four, of Gamma K_i, C_i and K_h1 (MODEL.md section 7)
  deterministic: {}
  ki_ci: {k_i: {cov: 0.1}, c_i: {cov: 0.1}}
  all_01: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.1}}   # the paper's all_0.1
  kh1_04: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.4}}   # the paper's kh1_0.4
c_elec: 6.0  # W, the bound on E{pi_elec} (section 7)
fixed: {m_c: 0.3, m_h: 0.5, eccentricity: 0.01}  # section 7's masses and Delta
