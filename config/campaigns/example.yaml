# An example campaign: `auvftc campaign config/campaigns/example.yaml --out runs/example --report runs/example/report.md`
# (docs/campaigns.md explains every key). 2 scenarios x 3 controllers x 3 seeds x 2 draws = 36 runs.
seed: 1
scenarios:
  - ../vehicle_realistic.yaml              # a path relative to this file
  - name: figure8                          # the same vehicle on another reference
    config: vehicle_realistic              # a preset name
    set: {trajectory.kind: figure8, trajectory.radius: 4}
set:                                       # dotted config keys, applied to every scenario
  simulation.duration_s: 120
  simulation.steady_from_s: 30
controllers: [paper, dsc, pid]
seeds: 3                                   # noise seeds per run: disturbance.seed, sensors.seed
draws: 2                                   # perturbation draws per scenario
perturbations:
  plant.mass_factor: {uniform: [0.85, 1.15]}                 # model/plant mismatch
  plant.damping_factor: {normal: [1.0, 0.15], clip: [0.6, 1.4]}
  sensors.gps.noise_std_m: {choice: [0.03, 0.05, 0.08]}
  plant.initial.x: {uniform: [-1.0, 1.0], op: add}           # initial offset from the scenario's value
  current: {speed: {uniform: [0.0, 0.3]}, bearing_deg: {uniform: [0, 360]}}
tune:                                      # auvftc tune --suite this file
  train: [vehicle_realistic]
  seeds: 1
  weights: {chatter: 0.0005, saturation: 0.5}
