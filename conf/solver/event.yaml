# The event-located Dormand-Prince 5(4) integrator with the sliding mode (docs/MODEL.md s2).
# Its options (rtol, max_steps, max_switches, max_step) are left null here: null takes the
# solver's default, which lives in one place, solver.EVENT_OPTIONS (rtol 1e-5).  Set one to
# override it, e.g. solver.rtol=1e-7; the cube records every option as resolved.
method: event
T: 10.0                     # s
impact_power: penetration   # penetration | position (eq. 16 as printed) | barrier_force ((k_i delta + c_i v) v)
