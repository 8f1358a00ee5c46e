# Issue 25's evidence (b), docs/control_law.md "The robust adaptive law": a start sweep. Each
# vehicle flies its own circle (relative: false, so it starts at the origin heading north) from a
# start d m outside it (plant.initial.y = -d) with its heading h deg off, d in 0, 2, 5, 10 and h in
# 0, 45, 90, 180, under the robust law and (32) as printed, 3 noise seeds each. Vehicles: the paper
# vessel as it would fly (vehicle_realistic), the BlueROV2 (its SITL scenario), and CyberShip II
# (config/cybership2.yaml, the identified model of Skjetne, Smogeli & Fossen 2004), which no other
# suite flies. The rows carry transient.* (tools/metrics.py transient_metrics): the settling time
# into 0.25 m, the largest position error against the 2 (d + 1 m) corridor, the heading swing
# after the first 10 s; the steady window is the last 120 s.
#   auvftc campaign config/campaigns/robust_starts.yaml --workers 2 --out runs/robust_starts
#   python -m auvftc.tools.campaign.evidence runs/robust_starts/runs.csv --starts     # the tables
seed: 1
scenarios:
  - name: vehicle_realistic
    config: ../scenarios/vehicle_realistic.yaml
  - name: bluerov2
    config: ../scenarios/bluerov2.yaml
  - name: cybership2
    config: ../cybership2.yaml
set:
  trajectory.relative: false
  plant.initial.x: 0.0
  simulation.duration_s: 240
  simulation.steady_from_s: 120
variants:
  - {d0: {plant.initial.y: 0.0}, d2: {plant.initial.y: -2.0}, d5: {plant.initial.y: -5.0},
     d10: {plant.initial.y: -10.0}}
  - {h0: {plant.initial.yaw_deg: 0.0}, h45: {plant.initial.yaw_deg: 45.0}, h90: {plant.initial.yaw_deg: 90.0},
     h180: {plant.initial.yaw_deg: 180.0}}
  - {robust: {controller.adaptation: robust}, paper: {controller.adaptation: paper}}
controllers: [paper]
seeds: 3
draws: 1
