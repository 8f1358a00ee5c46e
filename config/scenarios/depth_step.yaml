# Depth step on the BlueROV2 (a copy of config/bluerov2.yaml but for the mission): station keeping
# at the start position; the depth reference dives to 1 m at 0.2 m/s, holds it, and at 30 s steps
# to 5 m at once (a true step: rate_mps 0; the command filter and the saturation shape it). Issue
# 27's bar: settled (within 2 % of the step, 0.08 m) within 15 s, overshoot <= 0.1 m.

# ------------------------------------------------------------------------------ the vehicle
# x, y, z (depth) and heading: the plant dives (heave, buoyancy, surface, floor) and streams its
# depth, and the controller tracks all four (the 4-DOF law: docs/control_law.md, "4-DOF: depth").
dof: 4
# The simulated BlueROV2, as ArduSub's SITL models it: a rigid body with no added mass, no
# Coriolis terms, no linear damping and quadratic drag per body axis.
plant:
  # inertia: 10.5 kg for linear motion; yaw 2 m_s r^2 / 5 = 2 * 16.75 * 0.2^2 / 5 = 0.268 kg m^2
  # (a 16.75 kg, 0.2 m sphere)
  m11: 10.5
  m22: 10.5
  m33: 0.268
  coriolis: false
  # drag F = 1/2 rho A Cd |v| v with rho = 1023.6 kg/m^3, V = 4/3 pi 0.2^3 = 0.033510 m^3,
  # A = pi/4 (3V/4)^(2/3) = pi/4 * 0.025133^(2/3) = 0.067388 m^2:
  #   surge Cd 1.4: 0.5 * 1023.6 * 0.067388 * 1.4 = 48.285 N/(m/s)^2
  #   sway  Cd 1.8: 0.5 * 1023.6 * 0.067388 * 1.8 = 62.081 N/(m/s)^2
  #   yaw: 0.5 * 1.05 * A * 1000 * 0.2 = 0.5 * 1.05 * 0.067388 * 1000 * 0.2 = 7.0757 N m/(rad/s)^2
  Xu: 0
  Yv: 0
  Nr: 0
  Xuu: 48.285
  Yvv: 62.081
  Nrr: 7.0757
  # heave: the same 10.5 kg, drag Cd_z 2.0: 0.5 * 1023.6 * 0.067388 * 2.0 = 68.978 N/(m/s)^2; net
  # buoyancy SIM_BUOYANCY = 1, an upward specific force of 1 / 16.75 m/s^2 once fully submerged, on
  # the 10.5 kg: 10.5 / 16.75 = 0.62687 N (it rises at sqrt(0.62687 / 68.978) = 0.095 m/s at
  # neutral stick); it loses that buoyancy once its centre is less than half its 0.254 m height
  # below the surface (it floats there); the sea floor at 50 m
  mz: 10.5
  Zw: 0
  Zww: 68.978
  buoyancy_n: 0.62687
  height_m: 0.254
  floor_depth_m: 50
  rate_hz: 1000
  thruster_lag_s: 0          # the SITL applies motor thrust at once
  thrust_limits: null        # the limits are the thrusters' own (per motor, below)
  # The true thrusters: stick +-1000 -> pilot input +-0.5 (JS_GAIN_DEFAULT 0.5); vectored mixer of
  # the four horizontal motors (forward, lateral, yaw factors), clamped per motor to [-1, 1];
  # no thrust within +-0.0625 of neutral (25 us of the 400 us PWM half range), else
  # o |o| 51.48 N; yaw moment = sum thrust_i yaw_i * 0.25 m. Full stick on one axis alone:
  # 4 * 0.5^2 * 51.48 = 51.48 N surge or sway, 51.48 * 0.25 = 12.87 N m yaw; half stick gives a
  # quarter of that; top speed at full surge stick sqrt(51.48 / 48.285) = 1.03 m/s.
  # The vertical motors 5, 6 (throttle -1, roll +-1; thrust along body +z): z stick 0..1000 is a
  # throttle PWM 1500 + (z - 500) 0.8 * 0.5 * JS_THR_GAIN 1, so full z stick is output 0.5 on both,
  # 2 * 0.25 * 51.48 = 25.74 N up or down: 0.60 m/s descending, 0.62 m/s ascending.
  thrusters:
    gain: 0.5
    motors: [[-1, 1, 1], [-1, -1, -1], [1, 1, -1], [1, -1, 1]]
    yaw_arm_m: 0.25
    curve: {kind: deadband_quadratic, deadband: 0.0625, max_thrust_n: 51.48}
    vertical: [[-1, 1], [-1, -1]]
    throttle_gain: 1
  initial: {x: 0, y: 0, z: 0, yaw_deg: 0, u: 0, v: 0, r: 0, w: 0}  # at rest at the surface
# ArduSub's SITL has no current and no wave forcing.
disturbance:
  sine_amplitude: 0
  current_ned: [0, 0]
  random_std: 0
# What the vehicle streams is its EKF's output, not raw GPS: an IMU-propagated estimate, smooth,
# without the metre-level wander of a raw fix. Chosen (not measured on a vehicle): 0.02 m white
# noise per axis on the 10 Hz position and 0.1 deg on a 50 Hz heading, no latency (the EKF
# predicts its output to the present). The position rate is the 10 Hz of ArduSub's POSITION
# stream; ATTITUDE can be asked for at up to 50 Hz (EXTRA1 stream), one sample per control tick.
# Sensitivity (offline, 180 s, these gains): GPS noise 0 / 0.02 / 0.05 m -> position RMSE 0.010 /
# 0.015 / 0.035 m; compass noise 0.5 deg instead of 0.1 -> heading RMSE 0.25 instead of 0.11 deg.
# Depth: the pressure sensor as the EKF reports it (LOCAL_POSITION_NED z), chosen (not measured):
# 10 Hz, 5 mm white noise (a Bar30 resolves 2 mm of water), no latency.
sensors:
  gps: {rate_hz: 10, noise_std_m: 0.02, latency_s: 0}
  compass: {rate_hz: 50, noise_std_deg: 0.1, latency_s: 0}
  depth: {rate_hz: 10, noise_std_m: 0.005, latency_s: 0}

# ------------------------------------------------------------------------------ the controller
# The controller's model of the vehicle (M_hat, and with controller.nominal_model its damping and
# Coriolis feed-forward). Here the true values, so the preset shows what the method does with a
# right model. For a real vehicle, `auvftc calibrate` (manoeuvres) and `auvftc identify` (from
# logs) produce this section (and actuation's thrust curve) as a model file: pass it with --model.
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
  mz: 10.5
  Zw: 0
  Zww: 68.978
  buoyancy_n: 0.62687
# How the service turns its wrench into sticks: ArduSub's own path, inverted exactly per tick
# (the observer and the anti-windup see the wrench the chosen integer sticks really produce).
# Same numbers as plant.thrusters: on a real vehicle, JS_GAIN_DEFAULT and the thrust curve.
# The limits are the one-axis full-stick wrench; combined axes saturate earlier, per motor, and
# the map reports it (saturated = produced wrench off the request by > 1 % of full stick).
actuation:
  map: thrusters
  thrusters:
    gain: 0.5
    motors: [[-1, 1, 1], [-1, -1, -1], [1, 1, -1], [1, -1, 1]]
    yaw_arm_m: 0.25
    curve: {kind: deadband_quadratic, deadband: 0.0625, max_thrust_n: 51.48}
    vertical: [[-1, 1], [-1, -1]]
    throttle_gain: 1
  saturation: true
  limits: [51.48, 51.48, 12.87]
  limit_z: 25.74             # full z stick: 2 * 0.25 * 51.48 N up or down
  anti_windup: true
# Observer: slow in x/y (K1 = K2 = 3, ~1.7 rad/s) so the 10 Hz position steps do not reach
# nu_hat; yaw K1 = 10, K2 = 20 on the 50 Hz heading. Faster x/y (K1 5, K2 10) raises the force
# chatter (tick-to-tick RMS of X 0.75 -> 1.25 N) and costs position (0.015 -> 0.020 m).
observer:
  K1: [3, 3, 10]
  K2: [3, 3, 20]
  # Depth: the 10 Hz, 5 mm pressure reading is far cleaner than the position fix, so the heave
  # observer is faster (K1 5, K2 10: ~3 rad/s).
  K1_z: 5
  K2_z: 10
controller:
  kind: paper
  rate_hz: 50
  # f_hat = the model's -M^-1 D(nu) nu + the NN: the quadratic drag (12 N at the circle's
  # 0.5 m/s) is fed forward, the NN learns only what the model misses.
  nominal_model: true
  # z1 from the observer's eta_hat: with the raw 10 Hz fix the force chatter is 8x larger
  # (tick-to-tick RMS of X 0.75 -> 6.0 N) and position RMSE grows 0.015 -> 0.026 m.
  feedback: observer
  # 2 Euler sub-steps (100 Hz) per 20 ms tick: position RMSE 0.025 m with 1, 0.015 m with 2,
  # 0.019 m with 4.
  substeps: 2
  # Gains of the conservative vehicle tuning (config/vehicle_realistic.yaml), now multiplied by
  # the right inertia: M k1 k2 = 10.5 * 1 * 3 = 32 N/m in x/y, 0.268 * 3 * 10 = 8 N m/rad in yaw.
  # k1 = 2, k2 = 5 in x/y tracks no better (0.0153 m) and chatters more (X 0.75 -> 1.26 N).
  k1: [1, 1, 3]
  k2: [3, 3, 10]
  # Compensation gains: insensitive here (C = 2 / 5 / 15: position 0.0149 / 0.0150 / 0.0151 m).
  C1: 5
  C2: 5
  # Finite-time terms: sig(x)^0.6 has an infinite slope at 0, so near the origin they amplify
  # noise; x/y keep 0.3, yaw 0.1 (0.3 in yaw: r - r_d RMS 0.0049 instead of 0.0034 rad/s,
  # heading RMSE 0.135 instead of 0.112 deg).
  s1: [0.3, 0.3, 0.1]
  s2: [0.3, 0.3, 0.1]
  r: 0.6                     # the paper's fractional power
  # The command filter (15)-(17) sets the yaw limit cycle: with r1 = r2 = 30 in yaw, r - r_d
  # oscillates at ~1.9 Hz with 0.020 rad/s RMS (0.09 rad/s peak-to-peak; without any sensor
  # noise still 0.019 rad/s RMS); r1 = 100, r2 = 10 in yaw tracks alpha1 tightly: 0.0034 rad/s
  # RMS, 0.025 peak-to-peak (docs/ardusub.md). x/y keep 30/30: 10/10 cuts the force chatter
  # (X 0.75 -> 0.43 N) but costs position (0.015 -> 0.021 m).
  filter_r1: [30, 30, 100]
  filter_r2: [30, 30, 10]
  # Heave (the 4th row of the same law): the x/y gains on the same 10.5 kg (M k1 k2 = 31.5 N/m);
  # the heave NN (observer.rbf.w_grid and its bias) learns the buoyancy the model misses.
  k1_z: 1
  k2_z: 3
  C1_z: 5
  C2_z: 5
  s1_z: 0.3
  s2_z: 0.3
  filter_r1_z: 30
  filter_r2_z: 30
  # One Euler step per tick in heave (its time constants are seconds): the helix's steady depth
  # RMSE 0.0041 m instead of 0.0039 m with 2, for a cheaper step (auvftc bench, control_step_dof).
  substeps_z: 1
  # Adaptation: slow and leaky (the NN learns a bias, not the noise); gamma 0 (no NN) makes the
  # position RMSE 0.026 instead of 0.015 m (and the heading RMSE 0.035 instead of 0.112 deg);
  # gamma 20 drifts (0.12 m, 0.6 % saturated ticks); sigma 1 instead of 0.1: 0.019 m.
  gamma: 5
  sigma: 0.1
  # The adaptive law: robust = (32) with the weights projected onto the bound the thrust limits set,
  # no learning from what the actuators could not apply or faster than the position stream supports,
  # and, with the model fed forward (nominal_model), sigma above as (32)'s leakage against the fix noise
  # with no learning from a drive the fix noise alone explains (controller.robust.noise auto,
  # drive_dead_zone; docs/control_law.md, "The robust adaptive law").
  adaptation: robust
  # A start off the mission joins it on the rejoin ramp (failsafe.rejoin_*), not at saturation.
  start_ramp: true
  # The earth-frame current estimate (docs/control_law.md, "The water current").
  current:
    enabled: true
trajectory:
  kind: hold
  relative: true
  depth: {levels: [[0, 1], [30, 5]], rate_mps: 0, dive_rate_mps: 0.2}
simulation:
  duration_s: 80
  steady_from_s: 20

# ------------------------------------------------------------------------------ the service
link:
  connection: udpout:127.0.0.1:14555   # `auvftc sitl` overrides it; on a vehicle: docs/ardusub.md
  source_system: 255                   # ArduSub's GCS sysid (SYSID_MYGCS / MAV_GCS_SYSID)
  # LOCAL_POSITION_NED (float metres from the EKF origin) rather than GLOBAL_POSITION_INT, whose
  # 1e-7 deg lat/lon is a 1.1 cm x 0.75 cm grid here: a quantisation the size of the target.
  position_source: local
  stream_rates: {GLOBAL_POSITION_INT: 10, ATTITUDE: 50, LOCAL_POSITION_NED: 10}
  # SITL: the service arms and selects MANUAL. On a real vehicle the operator arms: set both false.
  arm_on_start: true
  set_manual_on_start: true
  arm_timeout_s: 30          # > sim.boot.arm_refused_s: arming is retried while refused
  ready_timeout_s: 120       # > sim.boot.ekf_gps_s: no tracking before the EKF uses GPS
  param_check_timeout_s: 1
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  pose_timeout_s: 0.5        # 5 missed 10 Hz fixes
  stop_timeout_s: 10
  stop_action: stop          # stop commanding: ArduSub goes neutral after RC_OVERRIDE_TIME (3 s)
  max_position_jump_m: 3
  max_speed_mps: 3           # 3x the top speed at full stick (1.03 m/s)
  conflict_action: stop
  # The fixes' 1-sigma noise, as the service is told it (the pose gate's allowance and the robust
  # law's dead zone): the simulated sensors' 0.02 m position, 0.1 deg yaw.
  position_noise_m: 0.02
  yaw_noise_deg: 0.1
  depth_noise_m: 0.005       # the depth sensor's (the robust law's heave dead zone)
  max_depth_m: 10            # deeper: held with the z stick at 750 (up), not neutral
recorder:
  directory: logs
  raw_frames: true
sim:
  # lockstep: the plant advances one control tick per setpoint (= 1 / controller.rate_hz)
  lockstep_step_s: 0.02
  pilot_timeout_s: 3         # RC_OVERRIDE_TIME: the last MANUAL_CONTROL is held 3 s, then neutral
  gcs_failsafe_s: 5          # FS_GCS_ENABLE: disarm ~5 s after the last GCS heartbeat
  ekf_status_rate_hz: 1      # EKF_STATUS_REPORT, as ArduSub sends it (1 Hz)
  autopilot: ardupilotmega
  # Start-up as ArduSub's SITL does it (wall time since the plant started, in lockstep too: a
  # lockstep run waits ~20 s of wall time before its first tracking tick; tests override these
  # to 0): arming refused for 5 s, EKF origin after 15 s, EKF on GPS after 20 s, before that a
  # dead-reckoned position off by (2, -1.5) m.
  boot:
    arm_refused_s: 5
    arm_refused_text: "Arm: Battery 1 unhealthy"
    ekf_origin_s: 15
    ekf_gps_s: 20
    ekf_offset_m: [2.0, -1.5]
