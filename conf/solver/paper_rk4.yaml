# The paper's RK4 scheme (docs/MODEL.md section 5), to reproduce the paper.  Its options
# (dt_free, dt_impact, approach, max_steps) are left null here: null takes the solver's
# default, solver.PAPER_OPTIONS (dt_free 1e-4 s, dt_impact 1e-5 s, approach 1e-3 m).
method: paper_rk4
T: 10.0                     # s
impact_power: penetration   # penetration | position | barrier_force
