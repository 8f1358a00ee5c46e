# CyberShip II: the 1:70 supply-ship model (1.255 m, 23.8 kg) of NTNU's Marine Cybernetics
# Laboratory, fully actuated by two main propellers with rudders and a bow tunnel thruster, with
# the horizontal-plane model identified from basin experiments in
#   R. Skjetne, O. N. Smogeli, T. I. Fossen, "A Nonlinear Ship Manoeuvering Model: Identification
#   and adaptive control with experiments for a model ship", Modeling, Identification and Control
#   25(1), 3-27, 2004 (the parameter table of CyberShip II).
# The source's values, in its sign convention (forces on the hull): m = 23.800 kg, Iz = 1.760 kg m^2,
# xg = 0.046 m; X_udot = -2.0, Y_vdot = -10.0, Y_rdot = 0, N_vdot = 0, N_rdot = -1.0;
# X_u = -0.72253, X_|u|u = -1.32742, X_uuu = -5.86643; Y_v = -0.88965, Y_|v|v = -36.47287,
# Y_r = -7.250, Y_|r|v = -0.805, Y_|v|r = -0.845, Y_|r|r = -3.450; N_v = 0.03130, N_|v|v = 3.95645,
# N_r = -1.900, N_|r|r = -0.750, N_|r|v = 0.080, N_|v|r = 0.130.
# Here (the vessel keys of docs/configuration.md, damping positive, D(nu) nu = [(Xu + Xuu|u|) u,
# (Yv + Yvv|v|) v + Yr r, (Nr + Nrr|r|) r + Nv v]):
#   m11 = m - X_udot = 25.8, m22 = m - Y_vdot = 33.8, m23 = m32 = m xg - Y_rdot = 1.0948,
#   m33 = Iz - N_rdot = 2.76 (the paper's example vessel has this inertia: its M is CyberShip II's;
#   its damping is not), Xu = 0.72253, Xuu = 1.32742, Yv = 0.88965, Yvv = 36.47287, Yr = 7.25,
#   Nv = -0.0313, Nr = 1.9, Nrr = 0.75.
# Not representable in the 3-DOF model and left out, of the plant and of the controller's model
# alike: the cubic surge drag X_uuu (0.73 N at 0.5 m/s, 0.02 N at the 0.15 m/s flown here), the
# cross terms Y_|r|v, Y_|v|r, Y_|r|r, N_|v|v, N_|r|v, N_|v|r.
# Ours, not the source's (the paper gives no actuator limits): thrust limits 2 N surge and sway,
# 1.5 N m yaw (of the order of the model's propellers and bow thruster); the laboratory's
# motion-capture positioning as 20 Hz fixes with 0.005 m and 0.2 deg noise; no current (a basin).
# Gains: the paper vessel's structure (docs/control_law.md), the position loop slowed to the
# 30x smaller thrust (M k1 k2 = 25.8 x 0.5 x 1.5 = 19 N/m: 0.1 N per 5 mm of fix noise).
# Used by the start sweep of config/campaigns/robust_starts.yaml (issue 25's held-out vehicle).
plant:
  rate_hz: 1000
  initial: {x: 0.0, y: 0.0, yaw_deg: 0.0, u: 0.0, v: 0.0, r: 0.0}
  thrust_limits: [2, 2, 1.5]
  m11: 25.8
  m22: 33.8
  m33: 2.76
  m23: 1.0948
  m32: 1.0948
  Xu: 0.72253
  Xuu: 1.32742
  Yv: 0.88965
  Yvv: 36.47287
  Yr: 7.25
  Nv: -0.0313
  Nr: 1.9
  Nrr: 0.75
# The controller's model: the same identified model (what is left to learn is the disturbance).
model:
  m11: 25.8
  m22: 33.8
  m33: 2.76
  m23: 1.0948
  m32: 1.0948
  Xu: 0.72253
  Xuu: 1.32742
  Yv: 0.88965
  Yvv: 36.47287
  Yr: 7.25
  Nv: -0.0313
  Nr: 1.9
  Nrr: 0.75
disturbance:
  sine_amplitude: [0.05, 0.05, 0.01]   # basin waves, the paper's d = A sin(w t) at 2.5 % of the thrust
  sine_omega: 1.0
  current_ned: [0.0, 0.0]
sensors:
  gps: {rate_hz: 20, noise_std_m: 0.005}
  compass: {rate_hz: 20, noise_std_deg: 0.2}
actuation:
  full_scale: [4, 4, 3]
  saturation: true
  limits: [2, 2, 1.5]
  anti_windup: true
observer:
  K1: [3, 3, 10]
  K2: [3, 3, 20]
controller:
  kind: paper
  rate_hz: 50
  feedback: observer
  substeps: 2
  k1: [0.5, 0.5, 2]
  k2: [1.5, 1.5, 6]
  C1: 5
  C2: 5
  s1: 0.1
  s2: 0.1
  r: 0.6
  filter_r1: 30
  filter_r2: 30
  gamma: 5
  sigma: 0.1
  # The robust law; k1 0.5 < K1 / K2 = 1 in surge and sway gives (32)'s drive the wrong sign there
  # (docs/control_law.md, "CyberShip II at rest"), so those axes do not learn (controller.robust.sign_aware).
  adaptation: robust
  start_ramp: true
  dsc:
    k1: [1, 1, 2]
    k2: [2, 2, 6]
  pid:
    wn: [1.0, 1.0, 2.0]
    zeta: [1.0, 1.0, 1.0]
    integral_ratio: 0.3
    integral_limit: [0.5, 0.5, 0.3]
trajectory:
  kind: circle
  radius: 5
  omega: 0.03                          # 0.15 m/s, the model's manoeuvring speeds in the source
simulation:
  duration_s: 300
  steady_from_s: 60
link:
  stream_rates: {GLOBAL_POSITION_INT: 20, ATTITUDE: 20}  # the service asks for the fixes' 20 Hz
  arm_on_start: true
  set_manual_on_start: true
  param_check_timeout_s: 0.3
sim:
  lockstep_step_s: 0.02
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  # the fixes' 1-sigma noise as the service is told it (the pose gate, the robust law's dead zone)
  position_noise_m: 0.005
  yaw_noise_deg: 0.2
