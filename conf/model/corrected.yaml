# The corrected model (docs/MODEL.md sections 2 and 3), the default: every switch in its
# corrected form.  Override one switch with model.rail_friction=printed.
rail_friction: dissipative   # dissipative | printed: eq. (11)'s -c_ext D^2 sin^2(alpha), a rail that injects energy
