# The paper's design study (docs/MODEL.md sections 7 and 8), written once: its 13 x 20 grid
# (grid.yaml), its four uncertainty cases, its bound on the electric power and its fixed masses and
# eccentricity.  sweep=robust, sweep=adaptive and sweep=sobol take these values (each
# sweep's defaults list `/paper@_here_: study`) and add or override their own.
defaults:
  - grid
  - _self_

cases:  # name: {field: {law, cov}}: the paper's four, of Gamma K_i, C_i and K_h1 (MODEL.md section 7)
  deterministic: {}
  ki_ci: {k_i: {cov: 0.1}, c_i: {cov: 0.1}}
  all_01: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.1}}   # the paper's all_0.1
  kh1_04: {k_i: {cov: 0.1}, c_i: {cov: 0.1}, k_h1: {cov: 0.4}}   # the paper's kh1_0.4
c_elec: 6.0  # W, the bound on E{pi_elec} (section 7)
fixed: {m_c: 0.3, m_h: 0.5, eccentricity: 0.01}  # section 7's masses and Delta
