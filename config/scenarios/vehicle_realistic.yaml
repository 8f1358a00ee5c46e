# A copy of config/vehicle_realistic.yaml: the paper's vehicle with thrust limits, GPS/compass noise, a current.
# The paper's vehicle as it would really fly: thrust limits, GPS/compass noise, a current,
# 50 Hz discrete control. Same code as the paper run: only configuration differs.
#
# Tuning rationale (numbers from `auvftc paper`, docs/paper_reproduction.md):
# - Paper gains amplify position noise by ~1e4 N/m (M k1 k2 = 25.8*15*30): with 0.05 m GPS noise
#   the command is pure saturation. Position-loop gains are cut to k1 = 1, k2 = 3 (M k1 k2 ~ 80 N/m),
#   yaw keeps more (k1 = 3, k2 = 10): the compass is ~6x less noisy (0.5 deg) and m33 is small.
# - The observer is slowed in x/y (K1 = 3, K2 = 3, about 1.7 rad/s) so the 10 Hz GPS steps do not
#   pass into nu_hat; yaw K1 = 10, K2 = 20.
# - feedback: observer uses eta_hat in z1 (14): the raw 10 Hz GPS steps otherwise reach the
#   command filter, whose derivative output X_2c_dot then chatters at tens of newtons.
# - substeps: 2 integrates filter, compensation, observer and NN at 100 Hz inside each 20 ms
#   tick: the finite-time filter's discrete chattering scales with the step. Measured over 300 s
#   (steady x/y RMSE, saturated ticks): 1 -> 0.022 m, 1.5 %; 2 -> 0.038 m, 0.3 %; 4 -> 0.050 m,
#   0.1 %; 10 -> 0.057 m, 0 %. Fewer substeps track tighter but chatter into the limits more;
#   2 keeps saturation rare at a fifth of the cost of 10.
# - s1 = s2 = 0.3: sig(x)^0.6 has infinite slope at 0, so the finite-time terms amplify noise
#   near the origin; 0.3 keeps their fast convergence far from it (steady saturation 12 % -> 0.1 %).
# - C1 = C2 = 5 to match the slower loops; Gamma = 5, sigma = 0.1 (the current is a slowly varying
#   bias the NN should learn without drifting).
# - Saturation at the thrust limits with the anti-windup of (20).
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
  duration_s: 600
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
