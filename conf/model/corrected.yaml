# The corrected model (docs/MODEL.md sections 2 and 3), the default: every switch in its
# corrected form.  Override one switch with model.rail_friction=printed or
# model.contact_velocity=printed; model=paper_printed selects every printed form at once.
rail_friction: dissipative   # dissipative | printed: eq. (11)'s -c_ext D^2 sin^2(alpha), a rail that injects energy
contact_velocity: exact      # exact | printed: eq. (13)'s h_dot - D alpha_dot cos(alpha) decides contact
