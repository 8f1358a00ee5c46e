"""Who may import whom (docs/architecture.md), checked on the source of every module of the
product: every ``import`` and ``from ... import`` (also inside functions, relative ones resolved
against the module's package) and every ``importlib.import_module`` / ``__import__`` call with a
literal name; a call with a computed name is itself a violation outside the CLI (which loads the
modules of its ``COMMANDS`` table by name: test_every_command_lives_in_commands_or_tools).

Every module is on one side (:data:`SIDES`, first match), and each side lists what of the product
it may import (:data:`MAY_IMPORT`), the standard library and the other installed packages aside:

- core (service/core) imports only the standard library (no I/O, concurrency or clock modules),
  numpy, auvftc.schema and itself; the service's other pure modules (the control step, the
  failsafe, the messages, calibrate's pieces, the event codes: ``PURE``) what core may, core and
  each other;
- service/io (the adapters: link, recorder, live view) the shared modules, procs, core, the pure
  modules and itself, never the loop, the app or the other service modules that compose it;
- service never imports sim_bridge, tools, missions, commands or the CLI, nor the offline
  accelerator (auvftc.jit, numba: on the vehicle's install only where the plant runs);
- sim_bridge imports of service only service.core (one listed exception), and no tools,
  missions, commands or CLI;
- the shared modules (auvftc.schema and its schema_* parts, config, config_build, contract,
  errors, connection, extras) import only each other; procs (child processes) only errors and contract;
- the log library (tools/logs, tools/metrics) imports of the product only the package, errors,
  contract, extras, service.core.frames and itself: no config, service, plant, missions or other
  tool;
- a tool package (identify, campaign, robustness) the sides, missions, procs, the log library and
  itself, never another tool package; reports (bench, the paper report) every tool package;
- missions (auvftc/missions: what the commands run) the sides, procs, the log library and
  identify (calibrate identifies its flight), never a tool that runs missions (campaign,
  robustness, reports: they import missions);
- a command (auvftc/commands) the sides, missions and tools, never another command;
- the CLI only the shared modules (the commands by name, when one runs);
- nothing imports a command or the CLI (``auvftc.__main__`` aside).

No module uses a private name (``_x``) of a module outside its own package: ``from auvftc.config
import _merge`` or ``config._merge(...)`` in a tool is a violation (the config module has a public
API for what a tool needs).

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
COMMAND_LINES = 150
SCHEMA = ("auvftc.schema", "auvftc.schema_fields", "auvftc.schema_sensors", "auvftc.schema_sim",
          "auvftc.schema_current", "auvftc.schema_failsafe")
SHARED = (*SCHEMA, "auvftc.config", "auvftc.config_build", "auvftc.contract", "auvftc.errors", "auvftc.connection",
          "auvftc.extras")
OFFLINE = ("auvftc.jit", "numba", "llvmlite")  # the optional accelerator: never in the service
PURE = ("auvftc.service.step", "auvftc.service.failsafe", "auvftc.service.messages", "auvftc.service.calibration",
        "auvftc.service.codes")
LOG_LIBRARY = ("auvftc.tools.logs", "auvftc.tools.metrics")
TOOLS = ("auvftc.tools.identify", "auvftc.tools.campaign", "auvftc.tools.robustness")
SIDES = (  # (side, the modules on it); the first match wins
    ("core", ("auvftc.service.core",)),
    ("pure", PURE),
    ("io", ("auvftc.service.io",)),
    ("service", ("auvftc.service",)),
    ("sim_bridge", ("auvftc.sim_bridge",)),
    ("shared", SHARED),
    ("procs", ("auvftc.procs",)),
    ("log library", LOG_LIBRARY),
    ("tool", TOOLS),
    ("reports", ("auvftc.tools.reports",)),
    ("tools", ("auvftc.tools",)),  # the package itself (its docstring)
    ("missions", ("auvftc.missions",)),
    ("commands", ("auvftc.commands",)),
    ("cli", ("auvftc.cli",)),
    ("main", ("auvftc.__main__",)),
    ("accelerator", ("auvftc.jit",)),  # numba for the plant (offline code)
    ("package", ("auvftc",)),  # auvftc/__init__: the version
)
PACKAGE = ("auvftc", "auvftc.__version__")  # what auvftc/__init__ defines
BASE = ("auvftc", *SHARED)  # the package (its __version__) and the shared modules
SIDES_BELOW = (*BASE, "auvftc.procs", "auvftc.service", "auvftc.sim_bridge", "auvftc.jit")
MAY_IMPORT: dict[str, tuple[str, ...]] = {  # "{own}": the module's own package (tools)
    "core": ("auvftc.service.core", *SCHEMA),
    "pure": ("auvftc.service.core", *SCHEMA, *PURE),
    "io": (*BASE, "auvftc.procs", "auvftc.service.core", *PURE, "auvftc.service.io"),
    "service": (*BASE, "auvftc.procs", "auvftc.service"),
    "sim_bridge": (*BASE, "auvftc.service.core", "auvftc.sim_bridge", "auvftc.jit"),
    "shared": SHARED,
    "procs": ("auvftc.errors", "auvftc.contract"),
    "log library": ("auvftc", "auvftc.errors", "auvftc.contract", "auvftc.extras", "auvftc.service.core.frames",
                    *LOG_LIBRARY),
    "tool": (*SIDES_BELOW, "auvftc.missions", *LOG_LIBRARY, "{own}"),
    "reports": (*SIDES_BELOW, "auvftc.missions", "auvftc.tools"),
    "tools": (),
    "missions": (*SIDES_BELOW, "auvftc.missions", *LOG_LIBRARY, "auvftc.tools.identify"),
    "commands": (*SIDES_BELOW, "auvftc.missions", "auvftc.tools"),
    "cli": BASE,
    "main": ("auvftc.cli",),
    "accelerator": (),
    "package": (),
}
SERVICE_SIDES = ("core", "pure", "io", "service")
# core and the pure modules: no I/O, concurrency or clock of their own (time is passed in)
NOT_IN_CORE = {"asyncio", "socket", "selectors", "subprocess", "threading", "multiprocessing", "signal", "time",
               "os", "io", "pathlib", "shutil", "logging"}
# the SITL plant signs and checks MAVLink 2 frames with the service's signing code (one key
# loader and one timestamp store for both ends of the link)
ALLOWED = {("auvftc.sim_bridge.endpoint", "auvftc.service.io.signing")}
DYNAMIC = "<an import with a computed name>"
DYNAMIC_OK = {"auvftc.cli"}  # loads the modules its COMMANDS table names


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def side(module: str) -> str | None:
    """The side ``module`` is on (None: on none, which test_every_module_is_on_a_side forbids)."""
    return next((s for s, prefixes in SIDES if any(
        module == p if p == "auvftc" else _under(module, p) for p in prefixes)), None)


def _package(module: str, is_package: bool) -> str:
    return module if is_package else module.rpartition(".")[0]


def _relative(module: str, is_package: bool, level: int, name: str | None) -> str:
    """``from <level dots><name> import ...`` in ``module``, as an absolute name."""
    base = _package(module, is_package)
    for _ in range(level - 1):
        base = base.rpartition(".")[0]
    return f"{base}.{name}" if name else base


def _literal(node: ast.AST | None, module: str, is_package: bool) -> str | None:
    """A string argument, or ``__name__`` / ``__package__`` of the module."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name) and node.id in ("__name__", "__package__"):
        return module if node.id == "__name__" else _package(module, is_package)
    return None


def _dynamic_import(node: ast.Call, module: str, is_package: bool) -> str | None:
    """The module an ``importlib.import_module(...)`` / ``__import__(...)`` call loads; DYNAMIC
    when its name is computed; None for any other call."""
    f = node.func
    if isinstance(f, ast.Name) and f.id == "__import__" or (
            isinstance(f, ast.Attribute) and f.attr == "__import__" and isinstance(f.value, ast.Name)):
        kind = "__import__"
    elif isinstance(f, ast.Name) and f.id == "import_module" or (
            isinstance(f, ast.Attribute) and f.attr == "import_module"):
        kind = "import_module"
    else:
        return None
    name = _literal(node.args[0] if node.args else None, module, is_package)
    if name is None:
        return DYNAMIC
    if kind == "import_module" and name.startswith("."):
        pkg_node = node.args[1] if len(node.args) > 1 else next(
            (k.value for k in node.keywords if k.arg == "package"), None)
        pkg = _literal(pkg_node, module, is_package)
        if pkg is None:
            return DYNAMIC
        level = len(name) - len(name.lstrip("."))
        return _relative(f"{pkg}.x", False, level, name.lstrip(".") or None)
    return name


def imports(source: str, module: str = "auvftc.x", is_package: bool = False) -> set[str]:
    """Every module (or ``module.name``) ``module``'s source imports: ``import`` / ``from ...
    import`` (relative ones resolved), literal ``importlib.import_module`` / ``__import__``
    calls; :data:`DYNAMIC` for a call with a computed name."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _relative(module, is_package, node.level, node.module) if node.level else node.module
            out.update(f"{base}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Call) and (name := _dynamic_import(node, module, is_package)):
            out.add(name)
    return out


def violations(module: str, targets: set[str]) -> list[str]:
    """The imports of ``module`` that break the rules of the module docstring."""
    where = side(module)
    if where is None:
        return [f"{module} is on no side"]
    allowed = [p.replace("{own}", ".".join(module.split(".")[:3])) for p in MAY_IMPORT[where]]
    bad = []
    for t in sorted(targets):
        top = t.split(".")[0]
        if t == DYNAMIC:
            ok = module in DYNAMIC_OK
        elif top != "auvftc":  # the standard library and the installed packages
            ok = (where not in ("core", "pure") or top == "numpy" or (
                top in sys.stdlib_module_names and top not in NOT_IN_CORE)) and not (
                where in SERVICE_SIDES and top in OFFLINE)
        else:
            ok = (any(m == module and _under(t, a) for m, a in ALLOWED)
                  or any(t in PACKAGE if p == "auvftc" else _under(t, p) for p in allowed))
        if not ok:
            bad.append(f"{module} ({where}) imports {t}")
    return bad


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute) and (head := _dotted(node.value)):
        return f"{head}.{node.attr}"
    return None


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_uses(source: str, module: str, is_package: bool, modules: set[str]) -> list[str]:
    """Private names (``_x``) of another package's modules that ``module`` imports or reads
    (``from auvftc.config import _merge``, ``config._merge``)."""
    own = _package(module, is_package)
    tree = ast.parse(source)
    bound: dict[str, str] = {}  # local name -> the product module it names
    found: list[str] = []

    def check(owner: str, name: str) -> None:
        if owner in modules and _private(name) and _package(owner, owner + ".__init__" in modules) != own:
            found.append(f"{module} uses {owner}.{name}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.asname:
                    bound[a.asname] = a.name
                else:
                    bound[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = _relative(module, is_package, node.level, node.module) if node.level else node.module
            for a in node.names:
                if f"{base}.{a.name}" in modules:
                    bound[a.asname or a.name] = f"{base}.{a.name}"
                else:
                    check(base, a.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and (head := _dotted(node.value)):
            first, _, rest = head.partition(".")
            if first in bound:
                check(f"{bound[first]}.{rest}" if rest else bound[first], node.attr)
    return sorted(set(found))


def _modules() -> list[tuple[str, Path]]:
    out = []
    for tree, pkg in TREES.items():
        for p in sorted((ROOT / tree).rglob("*.py")):
            parts = p.relative_to(ROOT / tree).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out.append((".".join((pkg, *parts)), p))
    return out


def _module_names() -> set[str]:
    """The modules, and each package also as ``pkg.__init__`` (what :func:`private_uses` reads)."""
    return {m for m, _ in _modules()} | {f"{m}.__init__" for m, p in _modules() if p.name == "__init__.py"}


def test_the_tree_has_the_parts_the_rules_name() -> None:
    names = {m for m, _ in _modules()}
    for _, prefixes in SIDES:
        for p in prefixes:
            assert p in names, p


def test_every_module_is_on_a_side() -> None:
    assert [m for m, _ in _modules() if side(m) is None] == []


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
    assert violations(module, imports(path.read_text(), module, path.name == "__init__.py")) == []


@pytest.mark.parametrize("module,path", _modules(), ids=lambda v: v if isinstance(v, str) else "")
def test_no_private_name_of_another_package(module: str, path: Path) -> None:
    assert private_uses(path.read_text(), module, path.name == "__init__.py", _module_names()) == []


@pytest.mark.parametrize("module,source,bad", [
    ("auvftc.service.core.observer", "import asyncio", True),
    ("auvftc.service.core.observer", "from auvftc.service.io import topics", True),
    ("auvftc.service.core.observer", "from ..io import topics", True),
    ("auvftc.service.core.observer", "from ..io.topics import TOPICS", True),
    ("auvftc.service.core.observer", "from .. import loop", True),
    ("auvftc.service.core.observer", "from . import rbf\nfrom .frames import wrap", False),
    ("auvftc.service.core.observer", "import importlib\nimportlib.import_module('auvftc.service.io.topics')", True),
    ("auvftc.service.core.observer", "__import__('auvftc.service.loop')", True),
    ("auvftc.service.core.observer", "import importlib\nimportlib.import_module('..io', __package__)", True),
    ("auvftc.service.core.observer", "import importlib\nimportlib.import_module('.rbf', package=__package__)",
     False),
    ("auvftc.service.core.observer", "from auvftc import config", True),
    ("auvftc.service.core.observer", "import math, numpy as np\nfrom auvftc.schema import Config", False),
    ("auvftc.service.io.recorder", "from ..loop import ControlLoop", True),
    ("auvftc.service.io.recorder", "from auvftc.service.app import Service", True),
    ("auvftc.service.io.recorder", "from . import topics\nfrom ..core.frames import wrap", False),
    ("auvftc.service.app", "def f():\n    from auvftc.sim_bridge.vehicle import SimulatedVehicle", True),
    ("auvftc.service.app", "from auvftc.cli import load_config", True),
    ("auvftc.service.loop", "from auvftc.tools import metrics", True),
    ("auvftc.service.app", "from auvftc.commands import run", True),
    ("auvftc.service.app", "import importlib\nimportlib.import_module(name)", True),
    ("auvftc.cli", "import importlib\nimportlib.import_module(name)", False),
    ("auvftc.cli", "from auvftc.service.app import Service", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc.service.app import Service", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc.service.core.model import VesselModel", False),
    ("auvftc.sim_bridge.endpoint", "from auvftc.service.io.signing import open_signing", False),
    ("auvftc.sim_bridge.vehicle", "from auvftc.service.io.signing import open_signing", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc import procs", True),
    ("auvftc.config", "from auvftc.service.core import model", True),
    ("auvftc.config", "from auvftc import procs", True),
    ("auvftc.procs", "from auvftc.sim_bridge.listening import listening_port", True),
    ("auvftc.procs", "from auvftc.contract import listening_port", False),
    ("auvftc.commands.simulate", "from auvftc.sim_bridge.vehicle import SimulatedVehicle", False),
    ("auvftc.commands.run", "from auvftc.service.app import Service", False),
    ("auvftc.sim_bridge.bridge", "from auvftc.commands import sim", True),
    ("auvftc.service.step", "import time", True),
    ("auvftc.service.step", "from auvftc.service.io import topics", True),
    ("auvftc.service.step", "from auvftc.service.failsafe import Failsafe, late_fix", False),
    ("auvftc.service.calibration.manoeuvres", "import asyncio", True),
    ("auvftc.service.core.tracking", "from auvftc.service.step import ControlStep", True),
    ("auvftc.commands.calibrate", "from auvftc.commands import run", True),
    ("auvftc.commands.calibrate", "from . import run", True),
    ("auvftc.commands.calibrate", "def f():\n    from auvftc.commands.run import resolve", True),
    ("auvftc.commands.simulate", "from auvftc.missions.offline import run", False),
    ("auvftc.commands.simulate", "from auvftc.tools.campaign import load_suite", False),
    ("auvftc.tools.reports.bench", "from auvftc.commands.simulate import run", True),
    ("auvftc.tools.robustness.faults", "from auvftc.cli import main", True),
    ("auvftc.tools.robustness.faults", "from ... import cli", True),
    ("auvftc.tools.robustness.faults", "import importlib\nimportlib.import_module('auvftc.cli')", True),
    ("auvftc.tools.robustness.faults", "from auvftc.tools.campaign import load_suite", True),
    ("auvftc.tools.robustness.faults", "from auvftc.tools.logs import runseries\nfrom . import cases", False),
    ("auvftc.tools.campaign.execute", "from auvftc.missions import offline", False),
    ("auvftc.tools.reports.bench_campaign", "from auvftc.tools.campaign import load_suite", False),
    ("auvftc.tools.logs.runseries", "from auvftc.service.core.frames import wrap", False),
    ("auvftc.tools.logs.runseries", "from auvftc.service.loop import ControlLoop", True),
    ("auvftc.tools.logs.runseries", "from auvftc.service.core.controller import PaperController", True),
    ("auvftc.tools.logs.runseries", "from auvftc import config", True),
    ("auvftc.tools.logs.runseries", "from auvftc.tools.identify import identify_logs", True),
    ("auvftc.tools.logs.runseries", "from auvftc.sim_bridge import vehicle", True),
    ("auvftc.tools.metrics", "from auvftc.tools.logs.runseries import run_series", False),
    ("auvftc.missions.offline", "from auvftc.commands import simulate", True),
    ("auvftc.missions.offline", "from auvftc.sim_bridge.vehicle import SimulatedVehicle", False),
    ("auvftc.missions.calibrate", "from auvftc.tools.identify import write_model", False),
    ("auvftc.missions.offline", "from auvftc.tools.campaign import load_suite", True),
    ("auvftc.service.loop", "from auvftc.missions.offline import run", True),
    ("auvftc.sim_bridge.vehicle", "from auvftc.missions import offline", True),
    ("auvftc.schema", "from auvftc.missions import offline", True),
    ("auvftc.schema", "from .config import load", False),
    ("auvftc.__main__", "from auvftc.cli import main", False),
    ("auvftc.service.core.model", "from auvftc.jit import jit", True),
    ("auvftc.service.core.model", "import numba", True),
    ("auvftc.service.loop", "from auvftc import jit", True),
    ("auvftc.service.app", "import numba", True),
    ("auvftc.service.step", "from auvftc import jit", True),
    ("auvftc.sim_bridge.kernel", "from auvftc.jit import jit", False),
])
def test_the_checker_flags_what_it_should(module: str, source: str, bad: bool) -> None:
    assert bool(violations(module, imports(source, module))) is bad


@pytest.mark.parametrize("module,source,bad", [
    ("auvftc.tools.campaign.load", "from auvftc import config as c\nc._merge(a, b)", True),
    ("auvftc.tools.campaign.load", "from auvftc.config import _merge", True),
    ("auvftc.tools.campaign.load", "import auvftc.config\nauvftc.config._compose('', '')", True),
    ("auvftc.tools.campaign.load", "from auvftc import config\nconfig.merge(a, b)", False),
    ("auvftc.tools.campaign.load", "from .checks import _x", False),
    ("auvftc.service.core.baselines", "from auvftc.service.core.controller import _f3", False),
    ("auvftc.tools.campaign.load", "def f(args):\n    return args._module", False),
    ("auvftc.cli", "from auvftc import config\nconfig._read('x')", False),
])
def test_the_private_name_check_flags_what_it_should(module: str, source: str, bad: bool) -> None:
    assert bool(private_uses(source, module, False, _module_names())) is bad
