# The same BlueROV2 mission as config/bluerov2.yaml (same plant, thrusters, sensors, gains,
# trajectory, service) flown the way the controller flew before it had its own vehicle model and
# ArduSub's thruster map: the only differences are marked "naive" below (a test checks that):
#   - model: the paper's 25.8 kg example vessel (the controller's M_hat), no nominal feed-forward
#     (controller.nominal_model: false: the NN learns all of f(nu), as in the paper);
#   - actuation.map: linear, stick 1000 = the thrusters' one-axis full-stick wrench, computed from
#     plant.thrusters: 4 * 0.5^2 * 51.48 = 51.48 N surge/sway, 51.48 * 0.25 = 12.87 N m yaw
#     (right at full stick; at half stick the thrusters give a quarter, the map assumes half).
# The comparison with config/bluerov2.yaml is in docs/ardusub.md.
dof: 4
plant:
  m11: 10.5
  m22: 10.5
  m33: 0.268
  coriolis: false
  Xu: 0
  Yv: 0
  Nr: 0
  Xuu: 48.285
  Yvv: 62.081
  Nrr: 7.0757
  mz: 10.5
  Zw: 0
  Zww: 68.978
  buoyancy_n: 0.62687
  height_m: 0.254
  floor_depth_m: 50
  rate_hz: 1000
  thruster_lag_s: 0
  thrust_limits: null
  thrusters:
    gain: 0.5
    motors: [[-1, 1, 1], [-1, -1, -1], [1, 1, -1], [1, -1, 1]]
    yaw_arm_m: 0.25
    curve: {kind: deadband_quadratic, deadband: 0.0625, max_thrust_n: 51.48}
    vertical: [[-1, 1], [-1, -1]]
    throttle_gain: 1
  initial: {x: 0, y: 0, z: 0, yaw_deg: 0, u: 0, v: 0, r: 0, w: 0}
disturbance:
  sine_amplitude: 0
  current_ned: [0, 0]
  random_std: 0
sensors:
  gps: {rate_hz: 10, noise_std_m: 0.02, latency_s: 0}
  compass: {rate_hz: 50, noise_std_deg: 0.1, latency_s: 0}
  depth: {rate_hz: 10, noise_std_m: 0.005, latency_s: 0}

model:                     # naive: the paper's vessel (eq. (1), Section 4)
  m11: 25.8
  m22: 33.8
  m33: 2.76
  Xu: 12
  Yv: 17
  Nr: 0.5
  Xuu: 2.5
  Yvv: 17
  Nrr: 0.1
  coriolis: true
  mz: 10.5                 # heave: the true values (the comparison is in the horizontal plane)
  Zw: 0
  Zww: 68.978
  buoyancy_n: 0.62687
actuation:
  map: linear                # naive: stick = 1000 tau / full_scale
  full_scale: [51.48, 51.48, 12.87]
  full_scale_z: 25.74        # the vertical motors at full z stick (exact there, a quarter at half)
  saturation: true
  limits: [51.48, 51.48, 12.87]
  limit_z: 25.74
  anti_windup: true
observer:
  K1: [3, 3, 10]
  K2: [3, 3, 20]
  K1_z: 5
  K2_z: 10
controller:
  kind: paper
  rate_hz: 50
  nominal_model: false       # naive: the NN learns all of f(nu)
  feedback: observer
  substeps: 2
  k1: [1, 1, 3]
  k2: [3, 3, 10]
  C1: 5
  C2: 5
  s1: [0.3, 0.3, 0.1]
  s2: [0.3, 0.3, 0.1]
  r: 0.6
  filter_r1: [30, 30, 100]
  filter_r2: [30, 30, 10]
  k1_z: 1
  k2_z: 3
  C1_z: 5
  C2_z: 5
  s1_z: 0.3
  s2_z: 0.3
  filter_r1_z: 30
  filter_r2_z: 30
  substeps_z: 1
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
  relative: true
  depth: {levels: [[0, 2]], dive_rate_mps: 0.2}
simulation:
  duration_s: 180
  steady_from_s: 20

link:
  connection: udpout:127.0.0.1:14555
  source_system: 255
  position_source: local
  stream_rates: {GLOBAL_POSITION_INT: 10, ATTITUDE: 50, LOCAL_POSITION_NED: 10}
  arm_on_start: true
  set_manual_on_start: true
  arm_timeout_s: 30
  ready_timeout_s: 120
  param_check_timeout_s: 1
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  pose_timeout_s: 0.5
  stop_timeout_s: 10
  stop_action: stop
  max_position_jump_m: 3
  max_speed_mps: 3
  conflict_action: stop
  # The fixes' 1-sigma noise, as the service is told it (the pose gate's allowance and the robust
  # law's dead zone): the simulated sensors' 0.02 m position, 0.1 deg yaw.
  position_noise_m: 0.02
  yaw_noise_deg: 0.1
  depth_noise_m: 0.005
  max_depth_m: 10
recorder:
  directory: logs
  raw_frames: true
sim:
  lockstep_step_s: 0.02
  pilot_timeout_s: 3
  gcs_failsafe_s: 5
  ekf_status_rate_hz: 1
  autopilot: ardupilotmega
  boot:
    arm_refused_s: 5
    arm_refused_text: "Arm: Battery 1 unhealthy"
    ekf_origin_s: 15
    ekf_gps_s: 20
    ekf_offset_m: [2.0, -1.5]
