# `auvftc run` on a real vehicle: ArduSub over a MAVLink router on the companion computer.
# 50 Hz control, saturation at the thrust limits with anti-windup, the conservative gains of
# config/vehicle_realistic.yaml (tuning rationale there). The operator arms and selects MANUAL.
actuation:
  full_scale: [100, 100, 25]     # force/moment at stick 1000: calibrate with JS_GAIN_* (docs/mavlink.md)
  saturation: true
  limits: [60, 60, 15]
  anti_windup: true
observer:
  K1: [3, 3, 10]
  K2: [3, 3, 20]
controller:
  kind: paper
  rate_hz: 50
  feedback: observer
  substeps: 2
  k1: [1, 1, 3]
  k2: [3, 3, 10]
  C1: 5
  C2: 5
  s1: 0.3
  s2: 0.3
  r: 0.6
  filter_r1: 30
  filter_r2: 30
  gamma: 5
  sigma: 0.1
  # The adaptive law: robust = (32) with the weights projected onto the bound the thrust limits set,
  # no learning from what the actuators could not apply, from fix noise, or faster than the position
  # stream supports (docs/control_law.md, "The robust adaptive law"); sigma above is the paper law's.
  adaptation: robust
  # A start off the mission joins it on the rejoin ramp (failsafe.rejoin_*), not at saturation.
  start_ramp: true
  # The earth-frame current estimate (docs/control_law.md, "The water current").
  current:
    enabled: true
trajectory:
  kind: circle
  radius: 5
  omega: 0.1
  relative: true                 # the circle starts where the vehicle is
link:
  connection: udpin:0.0.0.0:14551   # a router endpoint that sends to this port
  source_system: 255             # must equal the vehicle's SYSID_MYGCS / MAV_GCS_SYSID
  source_component: 191
  vehicle_system: 1
  vehicle_component: 1
  position_source: global
  stream_rates: {GLOBAL_POSITION_INT: 10, ATTITUDE: 20, LOCAL_POSITION_NED: 0}
  heartbeat_wait_s: 30
  heartbeat_timeout_s: 3
  arm_on_start: false
  set_manual_on_start: false
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  # Declare your fixes' 1-sigma noise: the pose gate's allowance and the robust law's dead zone are
  # sized from it (the defaults, 0.2 m and 2 deg, stop the learning below ~0.13 m of error at 10 Hz).
  position_noise_m: 0.2
  yaw_noise_deg: 2.0
  pose_timeout_s: 0.5
  stop_timeout_s: 10
  stop_action: stop              # stop commanding: ArduSub's FS_PILOT_INPUT takes over
  max_position_jump_m: 3
  max_speed_mps: 3
  conflict_action: stop
recorder:
  directory: logs
