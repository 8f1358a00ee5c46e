# Why the robust law loses to (32) on the BlueROV2 scenarios (docs/control_law.md, "The robust
# adaptive law", "Where it still loses"): the dead zone's size against the along-track bias the
# learning leaves, on two BlueROV2 scenarios (0.02 m fixes, exact model, the current estimate on)
# and the paper vessel (0.05 m fixes, no damping model), 8 noise seeds, the paper controller.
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
  robust: {controller.adaptation: robust}
  paper: {controller.adaptation: paper}
  learning_off: {controller.adapt: false}
  dead_zone_half: {controller.adaptation: robust, controller.robust.dead_zone: 0.5}
  leak_no_dead_zone: {controller.adaptation: robust, controller.robust.dead_zone: 0.0, controller.robust.sigma: 0.1}
controllers: [paper]
seeds: 8
draws: 1
