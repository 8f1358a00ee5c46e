# auvftc tune --controller paper --suite config/campaigns/comparison.yaml
# study paper:comparison in runs/tune/paper.study.db: 30 trials (30 complete, 0 failed), 3 runs each
# best objective 0.0452801 (trial 28); baseline (the preset gains) 0.0645544
# objective: mean steady position RMSE [m] + weighted chatter / saturation (weights: chatter 0.001, saturation 0.5)
controller:
  k1: [0.431294, 0.431294, 1.29388]
  k2: [12.585, 12.585, 41.95]
  C1: [2.50662, 2.50662, 2.50662]
  C2: [13.8461, 13.8461, 13.8461]
  s1: [0.324568, 0.324568, 0.324568]
  s2: [0.10412, 0.10412, 0.10412]
  filter_r1: [17.9559, 17.9559, 17.9559]
  filter_r2: [40.1165, 40.1165, 40.1165]
  gamma: 6.53147
  sigma: 0.00184238
observer:
  K1: [1.74017, 1.74017, 5.80056]
  K2: [3.64506, 3.64506, 24.3004]
