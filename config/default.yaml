# handpilot default flight profile: a living room, a DJI Ryze Tello, a 640x480 laptop webcam.
# Every key carries its unit. docs/profile-schema.md documents each one.
name: default
description: Living room, DJI Ryze Tello, laptop webcam at 640x480.

camera:
  width_px: 640
  height_px: 480
  horizontal_fov_deg: 60.0     # used when fx_px/fy_px/cx_px/cy_px are not given
  fps: 30.0

perception:
  model_path: null             # null: the bundle provisioned by tools/setup (see README)
  num_hands: 1
  min_detection_confidence: 0.5
  min_presence_confidence: 0.5
  min_tracking_confidence: 0.5
  retry_passes: [pad, flip]    # a frame with no hand is retried: padded inside a border, then mirrored
  retry_pad_fraction: 0.25     # that border per side, as a fraction of the longer image side
  retry_in_video: false        # retry in video mode too (up to 3x the cost on frames without a hand)
  image_mirror_ensemble: true  # stills only: also run on the mirrored image, keep the surer view per hand (2x cost)
  filter:
    enabled: true
    process_noise_px_per_s2: 1000.0  # std of the landmarks' acceleration, px/s^2
    measurement_noise_px: 3.0    # std of MediaPipe's landmark noise, px
    gate_hand_sizes: 1.0         # a jump of more than this many hand sizes in one frame is an outlier
    gate_reset_frames: 2         # rejected (outlier) frames in a row that restart the track
    max_prediction_s: 0.2
    drop_after_s: 0.5

gestures:
  model_path: null             # null: the shipped recogniser
  min_confidence: 0.6
  release_confidence: 0.4
  hold_s: 0.4
  release_s: 0.25
  lost_timeout_s: 0.3
  command_map:
    open_palm: detect
    ok: ok
    fist: stop
    thumbs_down: land
    point_up: up
    point_down: down
    point_left: left
    point_right: right
    v_sign: forward
    three: backward

trajectory:
  method: pnp
  smoothing: rts                # rts (default), spline, or ridge: the seed's global polynomial (docs/trajectory.md)
  ridge_degree: 7              # ridge: polynomial degree in normalised arc length (the seed's 7)
  ridge_lambda: 1.0e-10        # ridge: penalty (the seed's 1e-10)
  spline_smoothing: 1.0        # spline: s = this x N x measured noise variance (dimensionless)
  rts_process_noise_mps3: 3.0  # rts: RMS jerk expected of the hand, m/s^3 (measurement noise is measured)
  hand_size_scale: 1.0
  min_points: 15
  min_duration_s: 0.5
  min_length_m: 0.05
  max_gap_s: 0.5

flight_volume:
  right_m: [-1.0, 1.0]
  forward_m: [-1.0, 1.0]
  up_m: [0.5, 2.0]
  min_altitude_m: 0.3
  takeoff_height_m: 0.8
  target_size_m: 1.0
  axis_map: ["-x", "-z", "-y"]  # drone right, forward, up from camera axes (user's point of view)
  on_violation: scale          # scale (shrink about the hover point) or refuse a path that leaves the box
  margin_m: 0.1                # m, plans keep this far inside the box (room for tracking error)

limits:
  max_velocity_mps: [0.5, 0.5, 0.4]
  max_acceleration_mps2: [1.0, 1.0, 0.8]
  max_jerk_mps3: [4.0, 4.0, 3.0]
  max_yaw_rate_dps: 60.0

control:
  rate_hz: 20.0
  controller: closed-loop
  retiming: keep-speed
  position_gain_per_s: 1.5      # 1/s, closed-loop position feedback gain
  max_correction_mps: 0.3       # m/s, cap of the position feedback per axis
  response_lag_s: 0.25          # s, the first-order velocity lag assumed until identified in flight
  initial_velocity_gain: 0.78   # flown/commanded speed until learned online (the seed measured 0.78 on a Tello)
  command_delay_s: 0.1          # s, the rc delay assumed until identified in flight (docs/simulator.md)
  identification_hop_m: 0.1     # m, out and back on every axis before the first plan, to identify the drone
  settle_s: 1.0                 # s, the tracker holds the final point this long after the plan ends
  drift_std_mps: 0.002          # m/s, the slow horizontal drift the estimator expects (Gauss-Markov, from rest at takeoff)
  drift_time_constant_s: 10.0   # s, its correlation time (docs/planning.md, the estimate)
  drift_std_sizes_mps: []       # m/s, stds to weigh in flight, prior mean drift_std_mps (empty: that std alone; docs/planning.md)
  drift_time_constant_factors: [1.0]  # x drift_time_constant_s, the correlation times weighed
  excitation_max_mps: 0.06      # m/s, a wobble's most where the plan holds a speed mid-cell (active sensing of the drift; 0: none, else at least 0.05)
  excitation_hz: 1.0            # Hz, its frequency (docs/planning.md, active sensing)
  jog_speed_mps: 0.2
  confirm_timeout_s: 10.0
  realtime_priority: 10         # SCHED_FIFO priority of the loop on the real clock (1-99; 0: normal priority)

safety:
  battery_takeoff_min_pct: 30.0
  battery_land_pct: 15.0
  telemetry_timeout_s: 0.5
  telemetry_land_after_s: 3.0
  keepalive_period_s: 5.0
  hand_lost_pause_s: 1.0
  hand_lost_discard_s: 5.0
  max_flight_time_s: 300.0
  land_timeout_s: 10.0         # no telemetry after a land command: assume down after this
  geofence_lookahead_s: 0.25   # s, the estimate this far ahead at its velocity must stay inside the volume
  watchdog_timeout_s: 1.0      # s, no control tick this long while airborne: the watchdog thread lands the drone
  # the drone must follow what it is told (controller/flight/following.py): else hover, then land
  following_error_max_m: 0.5       # estimate this far from the plan's reference ...
  following_hold_s: 1.5            # ... or motion commanded and none measured, for this long
  following_min_command_mps: 0.15  # a commanded speed that must show in the telemetry
  following_min_measured_mps: 0.03 # under this the drone is not moving
  following_window_s: 2.0          # commanded vs measured velocity compared over this window
  following_anticorrelation: -0.5  # correlation at or under this on a commanded axis: the sign is wrong
  following_hover_s: 1.0           # hover this long after a trip, then land
  following_velocity_error_mps: 0.1  # flying a plan: reported velocity this far beyond its cell from the commands' response ...
  following_velocity_hold_s: 0.5     # ... for this long

backend:
  uri: sim
  connect_timeout_s: 5.0
  command_retries: 3
  sim:
    velocity_gain: 0.78
    velocity_time_constant_s: 0.25
    command_delay_s: 0.1                 # s, an rc takes effect this long after it is sent (Wi-Fi + drone)
    telemetry_rate_hz: 10.0
    velocity_noise_mps: 0.01
    drift_mps: 0.002                     # m/s, std of the slow drift (truth motion the telemetry cannot see)
    battery_pct: 90.0
    battery_drain_pct_per_min: 8.0
    takeoff_duration_s: 3.0
    land_duration_s: 2.5
    auto_land_after_s: 15.0
    seed: 0
    takeoff_height_m: 0.8                # m, where the drone hovers after its own takeoff
    drift_time_constant_s: 10.0          # s, correlation time of the slow drift (drift_mps is its std)
    height_noise_m: 0.005                # m, noise on the reported height (h, tof)
    battery_idle_drain_pct_per_min: 0.5  # %/min with motors off
    takeoff_min_battery_pct: 10.0        # %, below it takeoff answers 'error motor stop'
    auto_land_battery_pct: 5.0           # %, the drone lands itself below this
  tello:                                 # the real drone through djitellopy (docs/tello.md)
    takeoff_timeout_s: 20.0              # s, wait for takeoff's 'ok' (sent once the drone hovers)
    land_timeout_s: 10.0                 # s, wait for land's 'ok', per attempt
    no_motion_retry_s: 2.5               # s, no climb/descent in the state this long: command was lost, resend
    retry_pause_s: 0.5                   # s, pause before repeating a refused or unanswered command
    phase_from_state_s: 1.0              # s, a height held this long overrides the phase (auto-land)
    restart_state_thread: true           # restart djitellopy's state receiver when it dies
    state_thread_check_s: 0.5            # s, how often to check that receiver
    velocity_signs: [1, 1, 1]            # the axis convention: signs on (vgx, vgy, vgz); [-1, 1, 1] if forward reads negative
