# The event-located Dormand-Prince 5(4) integrator with the sliding mode (MODEL.md s2).
method: event
T: 10.0                     # s
impact_power: penetration   # penetration | position (eq. 16 as printed)
rtol: 1.0e-5
max_steps: 1000000
max_switches: 100000
