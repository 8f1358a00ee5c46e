# A fully actuated vehicle from the literature, with off-diagonal inertia: a BlueROV2 Heavy in the
# horizontal plane. Rigid-body mass, yaw inertia, added mass and damping are representative values
# of the BlueROV2 Heavy model of C. von Benzon, F. F. Sorensen, E. Uth, J. Jouffroy, J. Liniger,
# S. Pedersen, "An Open-Source Benchmark Simulator: Control of a BlueROV2 Underwater Robot",
# Journal of Marine Science and Engineering 10(12):1898, 2022 (m = 13.5 kg, Iz = 0.37 kg m^2,
# added mass 6.36 kg surge, 7.12 kg sway, 0.22 kg m^2 yaw; damping 13.7 N s/m surge,
# 141 / 217 N s^2/m^2 quadratic surge / sway, 1.5 N m s^2 quadratic yaw), as remembered, not
# re-checked against the publication. That model is diagonal in the horizontal plane; the
# sway-yaw coupling m23 = m32 = 0.4 kg m is added here (representative: a 2-3 cm longitudinal
# offset of the centre of gravity, m x_g, plus a small Y_rdot = N_vdot) so the model exercises the
# off-diagonal terms. Controller model = plant (a right model). Thrust: four vectored T200-class
# horizontal thrusters, taken as +-80 N surge/sway and +-20 N m yaw; linear stick map.
plant:
  rate_hz: 1000
  initial:
    x: 0.0
    y: 0.0
    yaw_deg: 0.0
    u: 0.0
    v: 0.0
    r: 0.0
  thrust_limits: [80, 80, 20]
  m11: 19.86
  m22: 20.62
  m33: 0.59
  m23: 0.4
  m32: 0.4
  Xu: 13.7
  Yv: 0.0
  Nr: 0.0
  Xuu: 141.0
  Yvv: 217.0
  Nrr: 1.5
  Yr: 0.0
  Nv: 0.0
  coriolis: true
disturbance:
  sine_amplitude: 0.1
  sine_omega: 1.0
  current_ned: [0.1, 0.05]
sensors:
  gps:
    rate_hz: 10
    noise_std_m: 0.05
  compass:
    rate_hz: 20
    noise_std_deg: 0.5
actuation:
  full_scale: [120, 120, 30]
  saturation: true
  limits: [80, 80, 20]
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
  m11: 19.86
  m22: 20.62
  m33: 0.59
  m23: 0.4
  m32: 0.4
  Xu: 13.7
  Yv: 0.0
  Nr: 0.0
  Xuu: 141.0
  Yvv: 217.0
  Nrr: 1.5
  Yr: 0.0
  Nv: 0.0
  coriolis: true
failsafe:
  # A hold for the position alone (a position dropout past coast_s, the yaw still arriving) keeps the
  # heading on the mission's with a yaw moment, surge and sway neutral (docs/mavlink.md, "Failsafes").
  hold_heading: true
  # The fixes' 1-sigma noise, as the service is told it (the pose gate's allowance and the robust
  # law's dead zone): the simulated sensors' 0.05 m position, 0.5 deg yaw.
  position_noise_m: 0.05
  yaw_noise_deg: 0.5
