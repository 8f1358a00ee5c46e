# Why the robust law lost to no learning on CyberShip II at rest (docs/control_law.md, "The robust
# adaptive law", "CyberShip II at rest"): the sign of what (32)'s drive learns through the observer,
# nu2 = delta (K1 / K2 - k1) / (1 + k1 k2) in steady state for a network error delta. The vehicle's own
# file (k1 0.5 < K1 / K2 = 1 in surge and sway) with the sign share on and off, the bound halved, the
# learning rate a third, and k1 or K1 moved to the other side of K1 / K2 = k1, each with learning
# off beside it; at rest on its circle, 300 s, 3 noise seeds, the paper controller.
#   auvftc campaign config/campaigns/robust_sign.yaml --workers 2 --out runs/robust_sign
#   python -m auvftc.tools.campaign.evidence runs/robust_sign/runs.csv
seed: 1
scenarios:
  - ../cybership2.yaml
variants:
  robust: {controller.adaptation: robust}                                   # the sign share: surge, sway 0
  learning_off: {controller.adapt: false}
  no_sign_share: {controller.robust.sign_aware: false}
  no_sign_share_half_bound: {controller.robust.sign_aware: false, controller.robust.weight_share: 0.5}
  no_sign_share_gamma_third: {controller.robust.sign_aware: false, controller.gamma: 1.667}
  k1_1: {controller.robust.sign_aware: false, controller.k1: [1, 1, 2]}      # K1 / K2 = k1: the sign share 1
  k1_1_off: {controller.adapt: false, controller.k1: [1, 1, 2]}
  k1_1.5: {controller.robust.sign_aware: false, controller.k1: [1.5, 1.5, 2]}
  k1_1.5_off: {controller.adapt: false, controller.k1: [1.5, 1.5, 2]}
  K1_1.5: {controller.robust.sign_aware: false, observer.K1: [1.5, 1.5, 10]}  # K1 / K2 = 0.5 = k1
  K1_1.5_off: {controller.adapt: false, observer.K1: [1.5, 1.5, 10]}
controllers: [paper]
seeds: 3
draws: 1
