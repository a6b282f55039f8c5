# The event-located integrator with the sliding mode (docs/MODEL.md s2).  Its options
# (integrator, rtol, max_steps, max_switches, max_step) are left null here: null takes the
# solver's default, which lives in one place, solver.EVENT_OPTIONS (integrator dopri5, the
# explicit Dormand-Prince 5(4); ark548 is the IMEX ARK5(4), free of the armature circuit's
# step limit) and solver.DEFAULT_RTOL (rtol 1e-5 for dopri5, 3e-6 for ark548).  Set one to
# override it, e.g. solver.integrator=ark548 or solver.rtol=1e-7; the cube records every
# option as resolved.
method: event
T: 10.0                     # s
impact_power: penetration   # penetration | position (eq. 16 as printed) | barrier_force ((k_i delta + c_i v) v)
