# What each part of the robust adaptive law buys (docs/control_law.md, "The robust adaptive law"):
# the public scenarios where the paper law and learning off differ most, and CyberShip II, flown with the whole robust law
# and with one part taken out at a time, 3 noise seeds, the paper controller.
#   auvftc campaign config/campaigns/robust_ablation.yaml --workers 2 --out runs/robust_ablation
#   python -m auvftc.tools.campaign.evidence runs/robust_ablation/runs.csv
# (the evidence tool's verdict columns compare "robust" with the ablations: there "ratio fails"
# means an ablation beat the whole law on some seed by more than 5 %).
seed: 1
scenarios:
  - ../scenarios/acoustic_hold.yaml
  - ../scenarios/bluerov2.yaml
  - ../scenarios/bluerov2_heavy.yaml
  - ../scenarios/far_start.yaml
  - ../scenarios/lawnmower.yaml
  - ../scenarios/vehicle_realistic.yaml
  # the held-out vehicle of the start sweep (robust_starts.yaml), at rest and from its worst start
  - {name: cybership2_rest, config: ../cybership2.yaml,
     set: {simulation.duration_s: 240, simulation.steady_from_s: 120}}
  - {name: cybership2_d10_h180, config: ../cybership2.yaml,
     set: {plant.initial.y: -10.0, plant.initial.yaw_deg: 180.0, simulation.duration_s: 240,
           simulation.steady_from_s: 120}}
set:
  controller.adaptation: robust
  # the dead zone on every row, bluerov2 too (robust.noise auto flies the leakage there: "Where the
  # dead zone lost"); the table in docs/control_law.md was made before robust.noise, with this law
  controller.robust.noise: dead_zone
variants:
  robust: {}
  no_projection: {controller.robust.weight_share: 10.0}   # the bound 10x farther out: in effect none
  no_saturation: {controller.robust.saturation: "off"}
  saturation_scale: {controller.robust.saturation: scale}  # the alternative to freeze
  no_dead_zone: {controller.robust.dead_zone: 0.0}
  no_rate_share: {controller.robust.rate_aware: false}
  no_start_ramp: {controller.start_ramp: false}
controllers: [paper]
seeds: 3
draws: 1
