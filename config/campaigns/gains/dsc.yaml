# auvftc tune --controller dsc --suite config/campaigns/comparison.yaml
# study dsc:comparison in runs/tune/dsc.study.db: 30 trials (30 complete, 0 failed), 3 runs each
# best objective 0.0659882 (trial 23); baseline (the preset gains) 0.0971498
# objective: mean steady position RMSE [m] + weighted chatter / saturation (weights: chatter 0.001, saturation 0.5)
controller:
  dsc:
    k1: [2.13949, 2.13949, 2.13949]
    k2: [4.16654, 4.16654, 8.33307]
  filter_r1: [23.6424, 23.6424, 23.6424]
  filter_r2: [9.42583, 9.42583, 9.42583]
