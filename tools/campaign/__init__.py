"""`auvftc campaign SUITE`: Monte Carlo campaigns of offline runs on a Dask cluster.

A campaign expands scenarios x controllers x seeds x perturbation draws into runs. Each run is
one :func:`auvftc.missions.offline.run` of its resolved config (a pure function of it), executed
by a Dask worker: a local cluster (one single-threaded worker process per core) or an existing
scheduler (``--scheduler tcp://HOST:PORT``: ``dask scheduler`` / ``dask worker``, dask-jobqueue,
Kubernetes; docs/campaigns.md). Results are one CSV row per run under ``--out``, appended and
flushed as runs finish; a rerun skips the runs already there (keyed by a hash of the run's
resolved config, controller, seed and draw). A run that raises, or whose worker dies more often
than the scheduler allows, is a row with its error, never the end of the campaign.

SUITE is a directory of scenario configs (full config YAMLs), a single config YAML, or a
campaign YAML (a file with ``scenarios:``)::

    seed: 1                      # base seed of the draws and of the noise seeds
    scenarios:
      - vehicle_realistic        # a preset name, or a path relative to this file
      - {name: fig8, config: vehicle_realistic, set: {trajectory.kind: figure8}}
    set: {simulation.duration_s: 60}       # dotted config keys applied to every scenario
    controllers: [paper, dsc, pid]
    seeds: 3                     # noise seeds per run (disturbance.seed, sensors.seed)
    draws: 2                     # perturbation draws per scenario
    perturbations:
      plant.mass_factor: {uniform: [0.8, 1.2]}
      plant.damping_factor: {normal: [1.0, 0.15], clip: [0.5, 1.5]}
      sensors.gps.noise_std_m: {choice: [0.02, 0.05, 0.1]}
      plant.initial.x: {uniform: [-1, 1], op: add}
      current: {speed: {uniform: [0, 0.3]}, bearing_deg: {uniform: [0, 360]}}
    tune: {train: [vehicle_realistic], weights: {chatter: 0.001, saturation: 0.5}}
    gains: {pid: gains/pid.yaml}  # config fragments (auvftc tune --out) for that controller's runs
    gains_apply_to: [vehicle_realistic]   # the scenarios that take them (default: all)

Draws depend on (seed, scenario name, draw index) only, and noise seeds on (seed, seed index):
every controller flies the same perturbed vehicles in the same noise (common random numbers).

The package: ``suite`` (the suite as data), ``checks`` and ``load`` (parsing and validating it),
``draws`` (runs and their draws), ``execute`` (one run on a worker), ``engine`` (Dask, tasks of
several runs), ``results`` (figures, rows, the CSV), ``stats`` (bootstrap intervals, win matrix),
``report`` and ``plots`` (the Markdown report and its box plots), ``command`` (``auvftc
campaign``), ``tune`` (``auvftc tune``: Optuna over the same engine).
"""

from auvftc.tools.campaign.command import add_engine_arguments, parse_controllers, parse_gains
from auvftc.tools.campaign.draws import RunSpec, apply_draw, dotted_get, draw_rng, expand, noise_seeds
from auvftc.tools.campaign.engine import CHUNK_S, Chunker, Completions, Engine, Progress, run_campaign
from auvftc.tools.campaign.execute import execute_run, execute_runs
from auvftc.tools.campaign.load import load_gains, load_scenario, load_suite
from auvftc.tools.campaign.report import report_preamble, write_report
from auvftc.tools.campaign.results import FIGURES, RESULTS_FILE, Results, figures, result_row, row_columns
from auvftc.tools.campaign.stats import aggregate, bootstrap, report_values
from auvftc.tools.campaign.suite import CONTROLLERS, Dist, Perturbation, Scenario, Suite, TuneSpec

__all__ = [
    "CHUNK_S", "CONTROLLERS", "FIGURES", "RESULTS_FILE", "Chunker", "Completions", "Dist", "Engine", "Perturbation",
    "Progress", "Results", "RunSpec", "Scenario", "Suite", "TuneSpec", "add_engine_arguments", "aggregate",
    "apply_draw", "bootstrap", "dotted_get", "draw_rng", "execute_run", "execute_runs", "expand", "figures",
    "load_gains", "load_scenario", "load_suite", "noise_seeds", "parse_controllers", "parse_gains", "report_preamble",
    "report_values", "result_row", "row_columns", "run_campaign", "write_report",
]
