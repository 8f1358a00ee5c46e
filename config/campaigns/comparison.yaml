# The controller comparison of docs/comparison.md: the scenario suite config/scenarios with
# shorter runs (each scenario's own vehicle, sensors and disturbance), no perturbation draws; the
# noise seeds differ per seed index and are common to the controllers. Gains: every controller's
# tuned by `auvftc tune` with the same budget (tune: and gains: below) on every scenario but
# bluerov2 and the current scenarios built on it, which keep its own preset for everyone.
#   auvftc campaign config/campaigns/comparison.yaml --controllers paper,dsc,pid --seeds 3 --workers 2 \
#       --out runs/comparison_tuned --report docs/comparison.md
# The same with each scenario's own (preset) gains, docs/comparison_presets.md:
#   auvftc campaign config/campaigns/comparison.yaml --no-gains --controllers paper,dsc,pid --seeds 3 \
#       --workers 2 --out runs/comparison --report docs/comparison_presets.md
seed: 1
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
  # currents on curved paths (bluerov2's vehicle and gains; docs/control_law.md, "The water current")
  - name: bluerov2_current
    config: ../scenarios/bluerov2_current.yaml
    set: {simulation.duration_s: 90, simulation.steady_from_s: 20}
  - name: current_step
    config: ../scenarios/current_step.yaml
    set: {simulation.duration_s: 120, simulation.steady_from_s: 20}      # the step at 60 s inside the window
  - name: current_turning
    config: ../scenarios/current_turning.yaml
    set: {simulation.duration_s: 300, simulation.steady_from_s: 20}     # the first 45 deg of the turn
  - name: lawnmower_current
    config: ../scenarios/lawnmower_current.yaml
    set: {simulation.duration_s: 250, simulation.steady_from_s: 20}     # the whole survey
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
