# Station keeping on acoustic-style positioning: position fixes at 1 Hz with 0.3 m noise per
# axis and 0.5 s latency (a USBL/LBL fix; the service is told the latency,
# observer.position_latency_s, and corrects the observer at the fix's own time), compass unchanged; the vehicle holds its start pose
# (trajectory hold) under a gusting current: 0.2 m/s mean, 0.1 m/s slow variation (60 s period)
# and a band-limited random force of 5 N, 5 N, 1 N m std (0.3 Hz bandwidth).
plant:
  rate_hz: 1000
  initial:
    x: 0.0
    y: 0.0
    yaw_deg: 30.0
    u: 0.0
    v: 0.0
    r: 0.0
  thrust_limits: [60, 60, 15]
disturbance:
  sine_amplitude: 0.1
  sine_omega: 1.0
  current_ned: [0.2, 0.0]
  current_variation: 0.1
  current_period_s: 60
  random_std: [5.0, 5.0, 1.0]
  random_bandwidth_hz: 0.3
sensors:
  gps:
    rate_hz: 1
    noise_std_m: 0.3
    latency_s: 0.5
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
  position_latency_s: 0.5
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
  kind: hold
  radius: 5
  omega: 0.1
  relative: true
simulation:
  duration_s: 300
  steady_from_s: 30
link:
  arm_on_start: true
  set_manual_on_start: true
  param_check_timeout_s: 0.3
  stream_rates:
    GLOBAL_POSITION_INT: 1  # the fixes come at the sensor's rate (the service asks for what it gets)
# Slow fixes through MAVLink (auvftc sitl): a fix a second, so the pose is up to ~1.5 s old before the
# next one (the hold waits longer than that), the gate is told the fixes' noise, and in a second
# between fixes this vehicle (60 N on 26 kg) can do more than the default 0.1 m/s^2 of unmodelled
# acceleration: with the defaults the gate rejected the vehicle's real motion as outliers and coasted.
# Offline (auvftc simulate) there is no gate or pose timeout; the noise sizes the robust law's dead zone.
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  pose_timeout_s: 2.5
  max_accel_mps2: 1.0
  # The fixes' 1-sigma noise, as the service is told it (the pose gate's allowance and the robust
  # law's dead zone): the simulated sensors' 0.3 m position, 0.5 deg yaw.
  position_noise_m: 0.3
  yaw_noise_deg: 0.5
sim:
  lockstep_step_s: 0.02
