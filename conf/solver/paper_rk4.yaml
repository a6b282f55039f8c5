# The paper's RK4 scheme (MODEL.md section 5), to reproduce the paper.
method: paper_rk4
T: 10.0                     # s
impact_power: penetration   # penetration | position
dt_free: 1.0e-4             # s
dt_impact: 1.0e-5           # s, while the penetration is below `approach`
approach: 1.0e-3            # m
max_steps: 50000000
