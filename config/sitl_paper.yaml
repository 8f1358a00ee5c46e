# SITL mission of the paper's example (docs/control_law.md; Table 3 initial state): `auvftc sitl`
# runs `auvftc sim` (the plant) and `auvftc run` (the service) from this one file, over UDP on
# 127.0.0.1. Paper plant, disturbance d = 0.1 sin(t), circle x_d = 5 sin(0.1 t),
# y_d = 5 - 5 cos(0.1 t); initial x = 1 m, y = 2 m, psi = 45 deg, u = v = 0.1 m/s, r = 0.3 rad/s.
# Paper gains (docs/control_law.md) at 50 Hz, no saturation, sensor noise off: with --lockstep the result
# must match `auvftc simulate --config config/sitl_paper.yaml` (same rate) within 10 % MSE.
plant:
  rate_hz: 1000
  initial: {x: 1.0, y: 2.0, yaw_deg: 45.0, u: 0.1, v: 0.1, r: 0.3}
  thrust_limits: null
disturbance:
  sine_amplitude: 0.1
  sine_omega: 1.0
sensors:
  gps: {rate_hz: 0, noise_std_m: 0.0}        # 0 = one sample per control tick
  compass: {rate_hz: 0, noise_std_deg: 0.0}
# The paper's gains peak at ~26 kN / 1.1 kN m in the first second (unphysical, docs/control_law.md). The
# stick scale must cover that without clipping; its resolution (full_scale / 1000 = 30 N) costs
# < 2 % MSE. Same scale on both sides (the plant decodes with it).
actuation:
  full_scale: [30000, 30000, 3000]
  saturation: false
observer:
  K1: 10
  K2: 50
controller:
  kind: paper
  rate_hz: 50
  k1: 15
  k2: 30
  C1: 30
  C2: 30
  s1: 1
  s2: 1
  r: 0.6
  filter_r1: 30
  filter_r2: 30
  gamma: 30
  sigma: 1
  adaptation: paper          # (32) as printed, no start ramp: the paper's method
  start_ramp: false
trajectory:
  kind: circle
  radius: 5
  omega: 0.1
  relative: false
simulation:
  duration_s: 120
  steady_from_s: 20
link:
  connection: udpout:127.0.0.1:14555   # `auvftc sitl` overrides the port
  position_source: local               # LOCAL_POSITION_NED: float metres (lat/lon 1e-7 deg is ~1 cm)
  stream_rates: {LOCAL_POSITION_NED: 50, ATTITUDE: 50, GLOBAL_POSITION_INT: 5}
  heartbeat_wait_s: 10
  param_check_timeout_s: 0.3           # the SITL plant has no parameters
  arm_on_start: true
  set_manual_on_start: true
failsafe:
  pose_timeout_s: 0.5
  stop_timeout_s: 10
  stop_action: neutral
  max_position_jump_m: 5
  max_speed_mps: 100                   # the paper transient reaches ~26 m/s
  max_accel_mps2: 1000                 # the pose gate's bound: the paper's unlimited thrust (30000 N / 25.8 kg)
recorder:
  directory: logs/sitl
sim:
  mode: realtime                       # `--lockstep` selects lockstep
  lockstep_step_s: 0.02                # = 1 / controller.rate_hz
  truth_rate_hz: 50
  pilot_timeout_s: 3.0
