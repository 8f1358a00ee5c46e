# Scheduled pose faults (sensors.faults) on config/vehicle_realistic.yaml (same vehicle, gains,
# noise and 5 m circle, which the vehicle flies turning at 0.1 rad/s): what the pose gate and the
# resume after a hold must survive. Times are simulation seconds since start (the SITL plant:
# since it started). Each fault alone, 20-40 s apart so the error settles in between:
#   40 s   3 m position jump (north) for 5 s          60 s   8 m position jump (north-east) for 5 s
#   100 s  position dropout for 5 s (yaw, heartbeat on) 130 s  NaN burst in every pose field, 1 s
#   150 s  30 deg yaw jump for 5 s                     175 s  a 2 pi (360 deg) yaw jump for 5 s
# (the dropout coasts, then holds keeping the heading: failsafe.hold_heading below; the NaN burst is a
# 1 s loss of all pose, yaw too: the service holds neutral after the pose timeout.)
# `auvftc simulate --config config/scenarios/pose_faults.yaml` flies it offline (no decoder there:
# a jump is taken as measured; a dropout or NaN coasts and holds as the service does);
# `auvftc sitl --lockstep --config config/scenarios/pose_faults.yaml` through the service.
plant:
  rate_hz: 1000
  initial: {x: 1.0, y: 2.0, yaw_deg: 45.0, u: 0.0, v: 0.0, r: 0.0}
  thrust_limits: [60, 60, 15]
disturbance:
  sine_amplitude: 0.1
  sine_omega: 1.0
  current_ned: [0.2, 0.0]
sensors:
  gps: {rate_hz: 10, noise_std_m: 0.05}
  compass: {rate_hz: 20, noise_std_deg: 0.5}
  faults:
    - {kind: jump, stream: position, start_s: 40, duration_s: 5, north_m: 3}
    - {kind: jump, stream: position, start_s: 60, duration_s: 5, north_m: 5.657, east_m: 5.657}
    - {kind: dropout, stream: position, start_s: 100, duration_s: 5}
    - {kind: nan, stream: pose, start_s: 130, duration_s: 1}
    - {kind: jump, stream: yaw, start_s: 150, duration_s: 5, yaw_deg: 30}
    - {kind: jump, stream: yaw, start_s: 175, duration_s: 5, yaw_deg: 360}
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
  # dsc (no compensation, no fractional terms): the uncompensated filter lag costs ~0.5 m at the
  # paper's k1 = 1; k1 = 3, k2 = 5 (yaw 3, 10) brings it back to a few cm with 2 % saturated ticks.
  dsc:
    k1: [3, 3, 3]
    k2: [5, 5, 10]
  # pid: wn = 2 rad/s in x/y (about what 0.05 m GPS noise allows before the D-term, fed by the
  # observer, chatters into the limits), 3 rad/s in yaw; critically damped; integral corner at
  # 0.3 wn clamped to 20 N / 5 N m so the current is trimmed out without windup.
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
  duration_s: 200
  steady_from_s: 30
# For `auvftc sitl --config config/vehicle_realistic.yaml`: the SITL plant is armed and put in
# MANUAL by the service (on a real vehicle the operator does that: config/default.yaml).
link:
  arm_on_start: true
  set_manual_on_start: true
  param_check_timeout_s: 0.3
sim:
  lockstep_step_s: 0.02
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  # The fixes' 1-sigma noise, as the service is told it (the pose gate's allowance and the robust
  # law's dead zone): the simulated sensors' 0.05 m position, 0.5 deg yaw.
  position_noise_m: 0.05
  yaw_noise_deg: 0.5
