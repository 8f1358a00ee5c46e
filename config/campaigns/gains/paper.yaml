# auvftc tune --controller paper --suite config/campaigns/comparison.yaml
# study paper:comparison in runs/tune/paper.study.db: 30 trials (30 complete, 0 failed), 3 runs each
# best objective 0.0435408 (trial 16); baseline (the preset gains) 0.0462767
# objective: mean steady position RMSE [m] + weighted chatter / saturation (weights: chatter 0.001, saturation 0.5)
controller:
  k1: [1.48024, 1.48024, 4.44072]
  k2: [1.76961, 1.76961, 5.89869]
  C1: [3.38555, 3.38555, 3.38555]
  C2: [15.7863, 15.7863, 15.7863]
  s1: [0.195258, 0.195258, 0.195258]
  s2: [0.230639, 0.230639, 0.230639]
  filter_r1: [38.3188, 38.3188, 38.3188]
  filter_r2: [23.7781, 23.7781, 23.7781]
  gamma: 3.34617
  sigma: 0.425133
observer:
  K1: [2.12437, 2.12437, 7.08123]
  K2: [2.88274, 2.88274, 19.2183]
