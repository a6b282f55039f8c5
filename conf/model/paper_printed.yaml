# @package _global_
# Every form the paper prints (docs/MODEL.md section 3): eq. (11)'s rail friction, eq. (13)'s
# contact velocity and eq. (16)'s impact power (the hammer's position, not the penetration).
# A switch given on the command line still wins, e.g. solver.impact_power=penetration.
model:
  rail_friction: printed
  contact_velocity: printed
solver:
  impact_power: position
