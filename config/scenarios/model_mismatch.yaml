# Model mismatch: the controller's model is the nominal vehicle (the model section, the
# defaults of config/vehicle_realistic.yaml); the simulated vehicle has 20 % less mass in surge
# and sway, 40 % more yaw inertia and 50 % more damping on every term. Circle of 5 m at 0.1 rad/s.
plant:
  rate_hz: 1000
  initial:
    x: 1.0
    y: 2.0
    yaw_deg: 45.0
    u: 0.0
    v: 0.0
    r: 0.0
  thrust_limits: [60, 60, 15]
  m11: 20.64
  m22: 27.04
  m33: 3.864
  Xu: 18.0
  Yv: 25.5
  Nr: 0.75
  Xuu: 3.75
  Yvv: 25.5
  Nrr: 0.15
disturbance:
  sine_amplitude: 0.1
  sine_omega: 1.0
  current_ned: [0.2, 0.0]
sensors:
  gps:
    rate_hz: 10
    noise_std_m: 0.05
  compass:
    rate_hz: 20
    noise_std_deg: 0.5
actuation:
  full_scale: [100, 100, 25]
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
  dsc:
    k1: [3, 3, 3]
    k2: [5, 5, 10]
  pid:
    wn: [2.0, 2.0, 3.0]
    zeta: [1.0, 1.0, 1.0]
    integral_ratio: 0.3
    integral_limit: [20, 20, 5]
trajectory:
  kind: circle
  radius: 5
  omega: 0.1
simulation:
  duration_s: 300
  steady_from_s: 30
link:
  arm_on_start: true
  set_manual_on_start: true
  param_check_timeout_s: 0.3
sim:
  lockstep_step_s: 0.02
model:
  m11: 25.8
  m22: 33.8
  m33: 2.76
  Xu: 12.0
  Yv: 17.0
  Nr: 0.5
  Xuu: 2.5
  Yvv: 17.0
  Nrr: 0.1
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  # The fixes' 1-sigma noise, as the service is told it (the pose gate's allowance and the robust
  # law's dead zone): the simulated sensors' 0.05 m position, 0.5 deg yaw.
  position_noise_m: 0.05
  yaw_noise_deg: 0.5
