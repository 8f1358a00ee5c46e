# Why the dead zone lost to (32) on the BlueROV2 scenarios (docs/control_law.md, "The robust
# adaptive law", "Where the dead zone lost"): the robust law's two noise defences (robust.noise) and
# the dead zone at half its size, on two BlueROV2 scenarios (0.02 m fixes, the model fed forward,
# the current estimate on) and the paper vessel (0.05 m fixes, no damping model), 8 noise seeds,
# the paper controller.
#   auvftc campaign config/campaigns/robust_bias.yaml --workers 1 --out runs/robust_bias
#   python -m auvftc.tools.campaign.evidence runs/robust_bias/runs.csv
# (the verdict columns compare "robust" with every other variant: "ratio fails" there only says
# that some variant beat the file's law on some seed by more than 5 %).
seed: 1
scenarios:
  - ../scenarios/bluerov2.yaml
  - ../scenarios/bluerov2_current.yaml
  - ../scenarios/vehicle_realistic.yaml
variants:
  robust: {controller.adaptation: robust}                    # robust.noise auto: leakage on the BlueROV2s
  paper: {controller.adaptation: paper}
  learning_off: {controller.adapt: false}
  dead_zone: {controller.adaptation: robust, controller.robust.noise: dead_zone}
  dead_zone_half: {controller.adaptation: robust, controller.robust.noise: dead_zone, controller.robust.dead_zone: 0.5}
  leakage: {controller.adaptation: robust, controller.robust.noise: leakage}
controllers: [paper]
seeds: 8
draws: 1
