# Table 3 of the paper: the comparison run, initial state x=1 m, y=2 m, psi=0.25 pi,
# u=v=0.1 m/s, r=0.3 rad/s; circle x_d = 5 sin(0.1 t), y_d = 5 - 5 cos(0.1 t); d = 0.1 sin(t).
# (u, v, r as in the Figures 2-7 run: "keep the other parameters unchanged"). Table 3 = RMSE over 0-100 s.
# Paper gains (docs/control_law.md), no saturation, continuous-time design run at 1 kHz.
plant:
  rate_hz: 1000
  initial: {x: 1.0, y: 2.0, yaw_deg: 45.0, u: 0.1, v: 0.1, r: 0.3}
disturbance:
  sine_amplitude: 0.1
  sine_omega: 1.0
observer:
  K1: 10
  K2: 50
  rbf: {u_grid: [-1, 2, 5], v_grid: [-1, 1, 5], r_grid: [-1, 1, 5], width: 0.6}
controller:
  kind: paper
  rate_hz: 1000
  k1: 15
  k2: 30
  C1: 30
  C2: 30
  s1: 1
  s2: 1
  r: 0.6
  filter_r1: 30
  filter_r2: 30
  filter_kappa: 1.0
  gamma: 30
  sigma: 1
  adaptation: paper          # (32) as printed, no start ramp: the paper's method
  start_ramp: false
actuation:
  saturation: false
trajectory:
  kind: circle
  radius: 5
  omega: 0.1
simulation:
  duration_s: 100
  steady_from_s: 20
