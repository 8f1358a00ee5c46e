# auvftc tune --controller pid --suite config/campaigns/comparison.yaml
# study pid:comparison in runs/tune/pid.study.db: 30 trials (30 complete, 0 failed), 3 runs each
# best objective 0.0478853 (trial 12); baseline (the preset gains) 0.0821137
# objective: mean steady position RMSE [m] + weighted chatter / saturation (weights: chatter 0.001, saturation 0.5)
controller:
  pid:
    wn: [1.39495, 1.39495, 2.09242]
    zeta: [0.415348, 0.415348, 0.415348]
    integral_ratio: 0.302519
