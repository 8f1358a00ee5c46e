"""One-way dependencies between the parts of the tree, checked on the source (every import
statement, also those inside functions):

- core (service/core) imports only the standard library (no I/O, concurrency or clock modules),
  numpy, auvftc.schema and itself;
- the service's other pure modules (the control step, the failsafe, the messages, calibrate's
  pieces: ``PURE``) import what core may, core, and each other;
- service never imports sim_bridge, tools, commands or the CLI, nor the offline accelerator
  (auvftc.jit, numba);
- sim_bridge imports nothing of service outside service.core (one listed exception), nor
  tools, commands or the CLI;
- the shared modules (auvftc.schema and its schema_* parts, config, config_build, contract,
  errors, connection, extras) import no service, sim_bridge, tools, missions, commands or CLI;
- missions (auvftc/missions: what the commands run, composed of the sides) import every side
  but no command and not the CLI; service and sim_bridge never import missions;
- nothing imports a command or the CLI: a command imports no other command, tools and missions
  none at all (the CLI loads the command modules by name, with importlib).

Commands are thin (parse, call the library, print): each module of auvftc/commands/ is at most
``COMMAND_LINES`` lines.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TREES = {"service": "auvftc.service", "sim_bridge": "auvftc.sim_bridge", "tools": "auvftc.tools",
         "auvftc": "auvftc"}
SIDES = ("auvftc.service", "auvftc.sim_bridge", "auvftc.tools", "auvftc.missions", "auvftc.commands", "auvftc.cli")
ENTRY = ("auvftc.commands", "auvftc.cli")  # what nothing imports (the CLI loads commands by name)
COMMAND_LINES = 150
SHARED = ("auvftc.schema", "auvftc.schema_fields", "auvftc.schema_sensors", "auvftc.schema_sim", "auvftc.config",
          "auvftc.config_build", "auvftc.contract", "auvftc.errors", "auvftc.connection", "auvftc.extras")
OFFLINE = ("auvftc.jit", "numba", "llvmlite")  # the optional accelerator: never on the vehicle
# the SITL plant signs and checks MAVLink 2 frames with the service's signing code (one key
# loader and one timestamp store for both ends of the link)
# core is pure maths: no I/O, no concurrency, no clock of its own (time is passed in)
NOT_IN_CORE = {"asyncio", "socket", "selectors", "subprocess", "threading", "multiprocessing", "signal", "time",
               "os", "io", "pathlib", "shutil", "logging"}
PURE = ("auvftc.service.step", "auvftc.service.failsafe", "auvftc.service.messages", "auvftc.service.calibration")
ALLOWED = {("auvftc.sim_bridge.endpoint", "auvftc.service.io.signing")}


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def imports(source: str) -> set[str]:
    """Every module (or ``module.name``) an ``import`` / ``from ... import`` names."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def violations(module: str, targets: set[str]) -> list[str]:
    """The imports of ``module`` that break the rules of the module docstring."""
    bad = []
    for t in sorted(targets):
        top = t.split(".")[0]
        if any(m == module and _under(t, a) for m, a in ALLOWED):
            continue
        pure = ((top in sys.stdlib_module_names and top not in NOT_IN_CORE) or top == "numpy"
                or _under(t, "auvftc.schema") or _under(t, "auvftc.service.core"))
        if _under(module, "auvftc.service.core"):
            ok = pure
        elif any(_under(module, p) for p in PURE):
            ok = pure or any(_under(t, p) for p in PURE)
        elif _under(module, "auvftc.service"):
            ok = not any(_under(t, s) for s in SIDES if s != "auvftc.service") and not any(
                _under(t, s) for s in OFFLINE)
        elif _under(module, "auvftc.sim_bridge"):
            ok = not any(_under(t, s) for s in SIDES if s != "auvftc.sim_bridge") or _under(
                t, "auvftc.service.core")
        elif module in SHARED:
            ok = not any(_under(t, s) for s in SIDES)
        elif any(_under(module, s) for s in ("auvftc.missions", "auvftc.tools", "auvftc.commands")):
            ok = not any(_under(t, s) for s in ENTRY)
        else:
            ok = True
        if not ok:
            bad.append(f"{module} imports {t}")
    return bad


def _modules() -> list[tuple[str, Path]]:
    out = []
    for tree, pkg in TREES.items():
        for p in sorted((ROOT / tree).rglob("*.py")):
            parts = p.relative_to(ROOT / tree).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out.append((".".join((pkg, *parts)), p))
    return out


def test_the_tree_has_the_parts_the_rules_name() -> None:
    names = {m for m, _ in _modules()}
    for m in ("auvftc.service.core.controller", "auvftc.service.app", "auvftc.sim_bridge.vehicle",
              "auvftc.tools.metrics", "auvftc.commands.simulate", "auvftc.commands.run", "auvftc.commands.sim",
              "auvftc.missions.offline", "auvftc.service.step",
              *SHARED):
        assert m in names, m


def test_every_command_lives_in_commands_or_tools() -> None:
    """The COMMANDS table names only modules of auvftc/commands/ and tools/ (command code in one
    place; service and sim_bridge hold no CLI)."""
    from auvftc.cli import COMMANDS

    names = {m for m, _ in _modules()}
    for name, (module, _, _) in COMMANDS.items():
        assert module in names, (name, module)
        assert _under(module, "auvftc.commands") or _under(module, "auvftc.tools"), (name, module)


def test_commands_are_thin() -> None:
    long = {p.name: n for p in sorted((ROOT / "auvftc" / "commands").glob("*.py"))
            if (n := len(p.read_text().splitlines())) > COMMAND_LINES}
    assert long == {}


@pytest.mark.parametrize("module,path", _modules(), ids=lambda v: v if isinstance(v, str) else "")
def test_imports_go_one_way(module: str, path: Path) -> None:
    assert violations(module, imports(path.read_text())) == []


@pytest.mark.parametrize("module,source,bad", [
    ("auvftc.service.core.observer", "import asyncio", True),
    ("auvftc.service.core.observer", "from auvftc.service.io import topics", True),
    ("auvftc.service.core.observer", "from auvftc import config", True),
    ("auvftc.service.core.observer", "import math, numpy as np\nfrom auvftc.schema import Config", False),
    ("auvftc.service.app", "def f():\n    from auvftc.sim_bridge.vehicle import SimulatedVehicle", True),
    ("auvftc.service.app", "from auvftc.cli import load_config", True),
    ("auvftc.service.loop", "from auvftc.tools import metrics", True),
    ("auvftc.service.app", "from auvftc.commands import run", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc.service.app import Service", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc.service.core.model import VesselModel", False),
    ("auvftc.sim_bridge.endpoint", "from auvftc.service.io.signing import open_signing", False),
    ("auvftc.sim_bridge.vehicle", "from auvftc.service.io.signing import open_signing", True),
    ("auvftc.config", "from auvftc.service.core import model", True),
    ("auvftc.commands.simulate", "from auvftc.sim_bridge.vehicle import SimulatedVehicle", False),
    ("auvftc.commands.run", "from auvftc.service.app import Service", False),
    ("auvftc.sim_bridge.bridge", "from auvftc.commands import sim", True),
    ("auvftc.service.step", "import time", True),
    ("auvftc.service.step", "from auvftc.service.io import topics", True),
    ("auvftc.service.step", "from auvftc.service.failsafe import Failsafe, late_fix", False),
    ("auvftc.service.calibration.manoeuvres", "import asyncio", True),
    ("auvftc.service.core.autopilot", "from auvftc.service.step import ControlStep", True),
    ("auvftc.commands.calibrate", "from auvftc.commands import run", True),
    ("auvftc.commands.calibrate", "def f():\n    from auvftc.commands.run import resolve", True),
    ("auvftc.commands.simulate", "from auvftc.missions.offline import run", False),
    ("auvftc.tools.reports.bench", "from auvftc.commands.simulate import run", True),
    ("auvftc.tools.robustness.faults", "from auvftc.cli import main", True),
    ("auvftc.missions.offline", "from auvftc.commands import simulate", True),
    ("auvftc.missions.offline", "from auvftc.sim_bridge.vehicle import SimulatedVehicle", False),
    ("auvftc.missions.calibrate", "from auvftc.tools.identify import write_model", False),
    ("auvftc.service.loop", "from auvftc.missions.offline import run", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc.missions import offline", True),
    ("auvftc.schema", "from auvftc.missions import offline", True),
    ("auvftc.service.core.model", "from auvftc.jit import jit", True),
    ("auvftc.service.core.model", "import numba", True),
    ("auvftc.service.loop", "from auvftc import jit", True),
    ("auvftc.service.app", "import numba", True),
    ("auvftc.service.step", "from auvftc import jit", True),
    ("auvftc.sim_bridge.kernel", "from auvftc.jit import jit", False),
])
def test_the_checker_flags_what_it_should(module: str, source: str, bad: bool) -> None:
    assert bool(violations(module, imports(source))) is bad
