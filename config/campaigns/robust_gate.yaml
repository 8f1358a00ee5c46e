# The robust law's gate on the averaged drive (docs/control_law.md, "The robust adaptive law",
# "Nothing to learn: the gate on the averaged drive"): the BlueROV2 scenarios where it acts
# (robust.noise auto flies the leakage there, the model fed forward), the file's law against the
# gate off (robust.drive_dead_zone 0: the law before it), at half its width, and averaged over 5 s
# instead of 2, with (32) as printed and learning off, 8 noise seeds, the paper controller.
#   auvftc campaign config/campaigns/robust_gate.yaml --workers 2 --out runs/robust_gate
#   python -m auvftc.tools.campaign.evidence runs/robust_gate/runs.csv
# (the verdict columns compare "robust" with every other variant: "ratio fails" there only says
# that some variant beat the file's law on some seed by more than 5 %).
seed: 1
scenarios:
  - ../scenarios/depth_step.yaml
  - ../scenarios/bluerov2.yaml
  - ../scenarios/bluerov2_current.yaml
  - ../scenarios/current_step.yaml
  - ../scenarios/current_turning.yaml
  - ../scenarios/lawnmower_current.yaml
variants:
  robust: {controller.adaptation: robust}                    # the gate: drive_dead_zone 2 over 2 s
  paper: {controller.adaptation: paper}
  learning_off: {controller.adapt: false}
  no_gate: {controller.adaptation: robust, controller.robust.drive_dead_zone: 0}
  gate_half: {controller.adaptation: robust, controller.robust.drive_dead_zone: 1}
  gate_5s: {controller.adaptation: robust, controller.robust.drive_filter_s: 5}
controllers: [paper]
seeds: 8
draws: 1
