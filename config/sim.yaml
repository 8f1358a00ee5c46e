# SITL plant for `auvftc sim` (sim_bridge): the paper's 3-DOF AUV (docs/control_law.md) as an
# ArduSub-like MAVLink/UDP endpoint (docs/mavlink.md). Units are SI unless the key says otherwise.
plant:
  m11: 25.8      # [kg]
  m22: 33.8      # [kg]
  m33: 2.76      # [kg m^2]
  Xu: 12.0       # [kg/s]
  Yv: 17.0       # [kg/s]
  Nr: 0.5        # [kg m^2/s]
  Xuu: 2.5       # [kg/m]
  Yvv: 17.0      # [kg/m]
  Nrr: 0.1       # [kg m^2]
  rate_hz: 1000  # RK4 step 1 ms; also the resolution of every stream schedule
  thruster_lag_s: 0.0
  thrust_limits: null

disturbance:
  sine_amplitude: 0.1   # d = 0.1 sin(t) on each axis [N, N, N m]
  sine_omega: 1.0       # [rad/s]

actuation:
  full_scale: [100.0, 100.0, 25.0]  # force/moment at stick 1000 [N, N, N m]

sensors:
  origin_lat_deg: 47.3769
  origin_lon_deg: 8.5417
  seed: 2
  system_time_rate_hz: 1.0
  gps:
    rate_hz: 10.0                 # GLOBAL_POSITION_INT, GPS_RAW_INT, LOCAL_POSITION_NED
    noise_std_m: 0.05
    velocity_noise_std_mps: 0.02
    bias_m: [0.0, 0.0]
    latency_s: 0.0
  compass:
    rate_hz: 20.0                 # ATTITUDE
    noise_std_deg: 0.5
    yaw_rate_noise_std_dps: 0.1
    bias_deg: 0.0
    latency_s: 0.0

sim:
  bind: 127.0.0.1
  port: 14555
  mode: realtime          # realtime | lockstep
  system_id: 1
  component_id: 1
  autopilot: ardupilotmega  # HEARTBEAT autopilot (generic = MAV_AUTOPILOT_GENERIC)
  gcs_sysid: 255          # SYSID_MYGCS / MAV_GCS_SYSID: pilot input accepted only from this sysid
  initial_mode: 19        # MANUAL
  pilot_timeout_s: 3.0    # RC_OVERRIDE_TIME: the last pilot input is held this long, then neutral
  gcs_failsafe_s: 0.0     # FS_GCS_ENABLE: disarm after this long without a GCS HEARTBEAT; 0 = off
  ekf_status_rate_hz: 0.0 # EKF_STATUS_REPORT; 0 = only when requested (SET_MESSAGE_INTERVAL 193)
  boot:                   # wall time since start; all 0 = ready at once
    arm_refused_s: 0.0    # arming refused (MAV_RESULT_FAILED + STATUSTEXT) this long
    arm_refused_text: "Arm: Battery 1 unhealthy"
    ekf_origin_s: 0.0     # before: GLOBAL_POSITION_INT lat = lon = 0, no LOCAL_POSITION_NED
    ekf_gps_s: 0.0        # before: position off by ekf_offset_m, GPS_RAW_INT no fix
    ekf_offset_m: [0.0, 0.0]
  truth_rate_hz: 50.0     # DEBUG_FLOAT_ARRAY "SIM_STATE"
  lockstep_step_s: 0.02   # = 1 / controller.rate_hz
  lockstep_resend_s: 0.1
  seed: 3
  impair_in: {loss: 0.0, delay_s: 0.0, jitter_s: 0.0, duplicate: 0.0, reorder: 0.0}
  impair_out: {loss: 0.0, delay_s: 0.0, jitter_s: 0.0, duplicate: 0.0, reorder: 0.0}
  require_signing: false
  signing_key_file: null
