# The paper's 13 x 20 design grid (docs/MODEL.md section 8), written once: the robust,
# adaptive and Sobol studies take it with the rest of the paper's study (study.yaml), the
# reproduction (sweep=reproduction) as the grid it checks the solver's steps on.
stiffness_ratio: [703, 826, 957, 1100, 1250, 1410, 1580, 1760, 1950, 2360, 2810, 3300, 3830]  # k_h1/m_h, rad^2/s^2
gap: [0.0, 0.002, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.010, 0.011, 0.012, 0.013, 0.014,
      0.016, 0.018, 0.020, 0.024, 0.028, 0.033, 0.038]  # g, m
