# Issue 25's evidence (a), docs/control_law.md "The robust adaptive law": every public scenario
# (config/scenarios/*.yaml, each with its own vehicle, sensors, disturbance, gains, duration and
# steady window) x 8 sensor/disturbance noise seeds x three adaptive laws, the paper controller
# only. Nothing is drawn (draws: 1, no perturbations): the seeds are the only randomness, and the
# three laws fly the same noise (common random numbers).
#   auvftc campaign config/campaigns/robust_scenarios.yaml --workers 2 --out runs/robust_scenarios \
#       --report runs/robust_scenarios/report.md
#   python -m auvftc.tools.campaign.evidence runs/robust_scenarios/runs.csv     # the tables
seed: 1
scenarios:
  - ../scenarios/acoustic_hold.yaml
  - ../scenarios/bluerov2.yaml
  - ../scenarios/bluerov2_current.yaml
  - ../scenarios/bluerov2_heavy.yaml
  - ../scenarios/buoyancy_step.yaml
  - ../scenarios/current_step.yaml
  - ../scenarios/current_turning.yaml
  - ../scenarios/depth_step.yaml
  - ../scenarios/downwelling.yaml
  - ../scenarios/far_start.yaml
  - ../scenarios/helix_dive.yaml
  - ../scenarios/lawnmower.yaml
  - ../scenarios/lawnmower_current.yaml
  - ../scenarios/model_mismatch.yaml
  - ../scenarios/pose_faults.yaml
  - ../scenarios/vehicle_realistic.yaml
variants:
  robust: {controller.adaptation: robust}     # what every scenario file flies
  paper: {controller.adaptation: paper}       # (32) as printed
  learning_off: {controller.adapt: false}     # no learning
controllers: [paper]
seeds: 8
draws: 1
