plant:
  m11: 10.5
  m22: 10.5
  m33: 0.268
  Xu: 0
  Yv: 0
  Nr: 0
  Xuu: 48.285
  Yvv: 62.081
  Nrr: 7.0757
  coriolis: false
  rate_hz: 1000
  thrusters:
    gain: 0.5
    motors: [[-1, 1, 1], [-1, -1, -1], [1, 1, -1], [1, -1, 1]]
    yaw_arm_m: 0.25
    curve: {kind: deadband_quadratic, deadband: 0.0625, max_thrust_n: 51.48}
  initial: {x: 0, y: 0, yaw_deg: 0, u: 0, v: 0, r: 0}
disturbance:
  sine_amplitude: 0
  current_ned: [0, 0]
sensors:
  gps: {rate_hz: 10, noise_std_m: 0.02}
  compass: {rate_hz: 50, noise_std_deg: 0.1}
model:
  m11: 10.5
  m22: 10.5
  m33: 0.268
  Xu: 0
  Yv: 0
  Nr: 0
  Xuu: 48.285
  Yvv: 62.081
  Nrr: 7.0757
  coriolis: false
actuation:
  map: thrusters
  thrusters:
    gain: 0.5
    motors: [[-1, 1, 1], [-1, -1, -1], [1, 1, -1], [1, -1, 1]]
    yaw_arm_m: 0.25
    curve: {kind: deadband_quadratic, deadband: 0.0625, max_thrust_n: 51.48}
  saturation: true
  limits: [51.48, 51.48, 12.87]
  anti_windup: true
observer:
  K1: [3, 3, 10]
  K2: [3, 3, 20]
controller:
  kind: paper
  rate_hz: 50
  nominal_model: true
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
  gamma: 5
  sigma: 0.1
trajectory:
  kind: circle
  radius: 5
  omega: 0.1
  relative: true
simulation:
  duration_s: 180
  steady_from_s: 20
link:
  position_source: local
  stream_rates: {GLOBAL_POSITION_INT: 10, ATTITUDE: 50, LOCAL_POSITION_NED: 10}
  arm_on_start: true
  set_manual_on_start: true
  param_check_timeout_s: 0.3
sim:
  lockstep_step_s: 0.02
  pilot_timeout_s: 3
  gcs_failsafe_s: 5
  ekf_status_rate_hz: 1
