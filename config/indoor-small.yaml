# A small room or an office corner: a tight box, gentle limits.
name: indoor-small
description: Small room, 1.2 m box, slow and gentle limits.

flight_volume:
  right_m: [-0.6, 0.6]
  forward_m: [-0.6, 0.6]
  up_m: [0.5, 1.5]
  min_altitude_m: 0.4
  takeoff_height_m: 0.8
  target_size_m: 0.8

limits:
  max_velocity_mps: [0.3, 0.3, 0.25]
  max_acceleration_mps2: [0.6, 0.6, 0.5]
  max_jerk_mps3: [2.0, 2.0, 1.5]
  max_yaw_rate_dps: 45.0

control:
  jog_speed_mps: 0.15
  # no drift-sensing wobble: within a 2 m/s^3 jerk limit a hover's cannot reach the report cells' edges at any
  # frequency (`handpilot profile check` says so), and one short of them says nothing of the drift
  excitation_max_mps: 0.0

safety:
  battery_takeoff_min_pct: 40.0
  battery_land_pct: 20.0
