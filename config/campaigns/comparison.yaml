# The controller comparison of docs/comparison.md: the scenario suite config/scenarios with
# shorter runs (each scenario's own vehicle, sensors, disturbance and preset gains), no
# perturbation draws; the noise seeds differ per seed index and are common to the controllers.
#   auvftc campaign config/campaigns/comparison.yaml --controllers paper,dsc,pid --seeds 3 --workers 2 \
#       --out runs/comparison --report docs/comparison.md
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
controllers: [paper, dsc, pid]
seeds: 3
draws: 1
