# The tuned comparison of docs/comparison.md with the adaptive law driven by the observer's
# correction (controller.nn_law: observer, docs/control_law.md) for the controllers that have it
# (paper, dsc): everything else as comparison.yaml (scenarios, seeds, the same tuned gains, which
# were tuned with the paper's law (32)). docs/comparison_nn_observer.md:
#   auvftc campaign config/campaigns/comparison_nn_observer.yaml --controllers paper,dsc,pid --seeds 3 \
#       --workers 2 --out runs/comparison_nn_observer --report docs/comparison_nn_observer.md
seed: 1
set: {controller.nn_law: observer}
scenarios:
  - name: lawnmower
    config: ../scenarios/lawnmower.yaml
    set: {simulation.duration_s: 120, simulation.steady_from_s: 20}      # the first two lines and the turn
  - name: model_mismatch
    config: ../scenarios/model_mismatch.yaml
    set: {simulation.duration_s: 90, simulation.steady_from_s: 30}
  - name: acoustic_hold
    config: ../scenarios/acoustic_hold.yaml
    set: {simulation.duration_s: 120, simulation.steady_from_s: 30}
  - name: far_start
    config: ../scenarios/far_start.yaml
    set: {simulation.duration_s: 120, simulation.steady_from_s: 60}
  - name: bluerov2_heavy
    config: ../scenarios/bluerov2_heavy.yaml
    set: {simulation.duration_s: 90, simulation.steady_from_s: 30}
  - name: vehicle_realistic
    config: ../scenarios/vehicle_realistic.yaml
    set: {simulation.duration_s: 90, simulation.steady_from_s: 30}
  - name: bluerov2
    config: ../scenarios/bluerov2.yaml
    set: {simulation.duration_s: 90, simulation.steady_from_s: 20}
controllers: [paper, dsc, pid]
seeds: 3
draws: 1
# The gains of the tuned comparison, for K = pid, dsc, paper (the same budget, sampler seed,
# training runs and objective for the three):
#   auvftc tune --controller K --suite config/campaigns/comparison.yaml --trials 30 --seed 0 --workers 2 \
#       --study runs/tune/K.study.db --out config/campaigns/gains/K.yaml
# Training: three scenarios built from config/vehicle_realistic.yaml, seed index 0. Held out (tuned
# gains, never trained on): far_start, acoustic_hold, and bluerov2_heavy (another vehicle that
# reuses the vehicle_realistic gains). bluerov2 keeps its own preset for every controller.
# Objective per run: steady position RMSE [m] + 0.001 x force chatter [N] (1 N of per-tick
# chatter = 1 mm of position error) + 0.5 x saturated fraction (10 % of ticks = 5 cm).
tune:
  train: [vehicle_realistic, lawnmower, model_mismatch]
  seeds: 1
  weights: {chatter: 0.001, saturation: 0.5}
gains: {pid: gains/pid.yaml, dsc: gains/dsc.yaml, paper: gains/paper.yaml}
gains_apply_to: [lawnmower, model_mismatch, acoustic_hold, far_start, bluerov2_heavy, vehicle_realistic]
