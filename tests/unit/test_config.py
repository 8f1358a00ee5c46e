"""Config validation: every class of problem names the file, the line and the key path."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from auvftc import config, schema
from auvftc.config import ConfigError, load, loads

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


def problems(tmp_path: Path, text: str, name: str = "bad.yaml") -> list[str]:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load(path)
    return info.value.problems


def assert_problem(line: str, path: Path | str, lineno: int, key: str, *fragments: str) -> None:
    assert line.startswith(f"{path}:{lineno}: {key}: "), line
    for frag in fragments:
        assert frag in line, (frag, line)


HEAVE_PLANT = "plant:\n  mz: 10\n  Zww: 69\n  buoyancy_n: 0.6\n"  # lines 2-5 after a first line
HEAVE_MODEL = "model:\n  mz: 10\n  Zww: 69\n  buoyancy_n: 0.6\n"
# (yaml, line, key path, fragments of the message)
CASES = {
    "wrong type": ("controller:\n  rate_hz: fast\n", 2, "controller.rate_hz", ("expected a number", "'fast'")),
    "int for bool": ("controller:\n  adapt: 1\n", 2, "controller.adapt", ("expected true or false", "got 1")),
    "float for int": ("controller:\n  substeps: 2.5\n", 2, "controller.substeps", ("expected an integer",)),
    "number for string": ("link:\n  connection: 14550\n", 2, "link.connection", ("expected a string",)),
    "mapping for number": ("plant:\n  m11:\n    a: 1\n", 3, "plant.m11", ("got a mapping",)),
    "scalar for section": ("plant: 3\n", 1, "plant", ("expected a mapping", "PlantConfig")),
    "out of range": ("controller:\n  r: 1.5\n", 2, "controller.r", ("> 0 and < 1", "got 1.5")),
    "below bound": ("plant:\n  m11: 0\n", 2, "plant.m11", ("> 0", "got 0")),
    "not finite": ("plant:\n  m22: .nan\n", 2, "plant.m22", ("got nan",)),
    "vector element range": ("observer:\n  K1: [1, -2, 3]\n", 2, "observer.K1[1]", ("> 0", "got -2")),
    "unknown key": ("controller:\n  rat_hz: 50\n", 2, "controller.rat_hz", ("unknown key", "did you mean rate_hz")),
    "unknown section": ("\nplantt:\n  m11: 3\n", 2, "plantt", ("unknown key", "did you mean plant")),
    "duplicate key": ("plant:\n  m11: 3\n  m11: 4\n", 3, "plant.m11", ("duplicate key",)),
    "bad enum": ("controller:\n  kind: lqr\n", 2, "controller.kind", ("one of paper, dsc, pid", "'lqr'")),
    "list too short": ("controller:\n  k1: [1, 2]\n", 2, "controller.k1", ("list of 3", "got 2 items")),
    "list too long": ("disturbance:\n  current_ned: [1, 2, 3]\n", 2, "disturbance.current_ned",
                      ("list of 2", "got 3 items")),
    "scalar for list": ("trajectory:\n  waypoints: 3\n", 2, "trajectory.waypoints", ("expected a list",)),
    "bad list item": ("trajectory:\n  waypoints:\n    - {x: 1, z: 2}\n", 3, "trajectory.waypoints[0].z",
                      ("unknown key",)),
    # cross-field checks point at the line of the key in the file
    "cross: control faster than plant": ("plant:\n  rate_hz: 100\ncontroller:\n  rate_hz: 200\n", 4,
                                         "controller.rate_hz", ("<= plant.rate_hz (100)", "got 200")),
    "cross: plant key only": ("plant:\n  rate_hz: 20\ncontroller:\n  kind: pid\n", 2,
                              "controller.rate_hz", ("<= plant.rate_hz (20)", "got 50")),
    "cross: timeouts": ("failsafe:\n  stop_timeout_s: 0.2\n", 2, "failsafe.stop_timeout_s",
                        ("> failsafe.pose_timeout_s (0.5)", "got 0.2")),
    "cross: one origin": ("link:\n  origin_lon_deg: 8.5\n", 2, "link.origin_lat_deg", ("or neither",)),
    "cross: rbf grid": ("observer:\n  rbf:\n    u_grid: [1, 0, 2.5]\n", 3, "observer.rbf.u_grid", ("hi > lo",)),
    "cross: too few waypoints": ("trajectory:\n  kind: waypoints\n  waypoints:\n    - {x: 1, y: 2}\n", 3,
                                 "trajectory.waypoints", ("at least 2", "got 1")),
    "cross: waypoints missing": ("trajectory:\n  kind: waypoints\n", 2, "trajectory.waypoints", ("at least 2",)),
    # dof 4: the heave parameters in plant and model, a start in the water, vertical motors
    "cross: dof 4, model without heave": (f"dof: 4\n{HEAVE_PLANT}model:\n  mz: 10\n", 6, "model.Zww",
                                          ("missing Zww, buoyancy_n",)),
    "bad dof": ("dof: 6\n", 1, "dof", ("one of 3, 4", "got 6")),
    "cross: dof 4, start above the surface": (f"dof: 4\n{HEAVE_PLANT}  initial: {{z: -1}}\n{HEAVE_MODEL}", 6,
                                              "plant.initial.z", ("between the surface and the floor", "got -1")),
    "cross: dof 4, no vertical motor": (f"dof: 4\n{HEAVE_PLANT}{HEAVE_MODEL}actuation:\n  thrusters:\n"
                                        "    vertical: [[0, 1]]\n", 12, "actuation.thrusters.vertical",
                                        ("cannot produce heave",)),
    "cross: heave calibration in 3-DOF": ("calibrate:\n  axes: [surge, heave]\n", 2, "calibrate.axes",
                                          ("heave needs dof: 4",)),
    "cross: depth band": ("calibrate:\n  min_depth_m: 6\n", 2, "calibrate.min_depth_m",
                          ("< calibrate.max_depth_m (5)", "got 6")),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_each_problem_names_file_line_and_key(tmp_path: Path, case: str) -> None:
    text, lineno, key, fragments = CASES[case]
    found = problems(tmp_path, text)
    assert len(found) == 1, found
    assert_problem(found[0], tmp_path / "bad.yaml", lineno, key, *fragments)


def test_every_problem_is_reported_at_once(tmp_path: Path) -> None:
    text = (
        "plant:\n"
        "  m11: -1\n"  # 2: range
        "  mass: 3\n"  # 3: unknown key
        "controller:\n"
        "  kind: lqr\n"  # 5: enum
        "  k1: [1, 2]\n"  # 6: list length
        "  rate_hz: fast\n"  # 7: type
        "failsafe:\n"
        "  stop_timeout_s: 0.1\n"  # 9: cross-field
    )
    found = problems(tmp_path, text)
    lines = [int(re.match(r".*?:(\d+): ", p).group(1)) for p in found]
    assert lines == [2, 3, 5, 6, 7, 9], found
    assert all(p.startswith(f"{tmp_path / 'bad.yaml'}:") for p in found)
    assert "\n".join(found) == str(ConfigError(found))


def test_no_spurious_cross_check_for_a_key_that_is_already_wrong(tmp_path: Path) -> None:
    found = problems(tmp_path, "failsafe:\n  pose_timeout_s: -1\n  stop_timeout_s: 0.2\n")
    assert len(found) == 1 and "failsafe.pose_timeout_s" in found[0], found


def test_yaml_syntax_error_names_file_and_line(tmp_path: Path) -> None:
    found = problems(tmp_path, "plant:\n  m11: 3\n  m22: [1, 2\n")
    assert len(found) == 1
    assert re.match(rf"{re.escape(str(tmp_path / 'bad.yaml'))}:\d+: not valid YAML: ", found[0]), found


def test_tab_indentation_is_a_syntax_error_with_its_line(tmp_path: Path) -> None:
    found = problems(tmp_path, "plant:\n\tm11: 3\n")
    assert found[0].startswith(f"{tmp_path / 'bad.yaml'}:2: not valid YAML"), found


def test_top_level_must_be_a_mapping(tmp_path: Path) -> None:
    assert_problem(problems(tmp_path, "- 1\n- 2\n")[0], tmp_path / "bad.yaml", 1, "<top>", "mapping of sections")


def test_non_string_key(tmp_path: Path) -> None:
    assert_problem(problems(tmp_path, "plant:\n  [a]: 1\n")[0], tmp_path / "bad.yaml", 2, "plant", "key name")


def test_empty_section_is_reported_not_crashing(tmp_path: Path) -> None:
    assert_problem(problems(tmp_path, "plant:\n")[0], tmp_path / "bad.yaml", 1, "plant", "got nothing")


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        load(tmp_path / "nope.yaml")
    (msg,) = info.value.problems
    assert msg.startswith(f"{tmp_path / 'nope.yaml'}: cannot read config file"), msg


def test_empty_file_gives_defaults(tmp_path: Path) -> None:
    (tmp_path / "empty.yaml").write_text("# nothing\n")
    cfg = load(tmp_path / "empty.yaml")
    assert cfg.source == str(tmp_path / "empty.yaml")
    assert config.to_dict(cfg) | {"source": "<defaults>"} == config.to_dict(config.Config())


def test_values_and_conveniences() -> None:
    cfg = loads(
        "controller:\n  k1: 2\n  rate_hz: 1e2\n"
        "link:\n  signing_key_file: null\n  origin_lat_deg: 47.0\n  origin_lon_deg: 8.5\n"
        "plant:\n  thrust_limits: [10, 10, 2]\n"
        "trajectory:\n  kind: waypoints\n  waypoints: [{x: 0, y: 0}, {x: 5, y: 1}]\n",
        "s.yaml",
    )
    assert cfg.controller.k1 == (2.0, 2.0, 2.0)  # scalar broadcast to a 3-vector
    assert cfg.controller.rate_hz == 100.0  # YAML 1.1 reads 1e2 as a string; we take the number
    assert cfg.link.signing_key_file is None
    assert cfg.plant.thrust_limits == (10.0, 10.0, 2.0)
    assert cfg.trajectory.waypoints[1] == schema.Waypoint(x=5.0, y=1.0)
    assert cfg.source == "s.yaml"


def test_quoted_number_stays_a_string() -> None:
    with pytest.raises(ConfigError, match=r"controller\.rate_hz: expected a number"):
        loads("controller:\n  rate_hz: '1e2'\n")


def test_check_config_dict_round_trips_and_hash_ignores_source() -> None:
    a = loads("controller:\n  kind: pid\n", "a.yaml")
    b = loads("controller:\n  kind: pid\n", "b.yaml")
    assert config.config_hash(a) == config.config_hash(b)
    assert config.config_hash(a) != config.config_hash(config.Config())
    assert config.replace(a, **{"controller.kind": "dsc"}).controller.kind == "dsc"


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_are_valid(path: Path) -> None:
    assert load(path).source == str(path)


def test_configuration_reference_is_up_to_date() -> None:
    from auvftc.tools.reports import config_reference

    doc = config_reference.DOC
    assert doc.exists() and doc.read_text(encoding="utf-8") == config_reference.render(), (
        "docs/configuration.md is out of date: run python -m auvftc.tools.reports.config_reference"
    )


def test_every_field_is_documented() -> None:
    import dataclasses
    import typing

    undocumented = []
    todo: list[type] = [schema.Config]
    while todo:
        cls = todo.pop()
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            subs = [t for t in (hints[f.name], *typing.get_args(hints[f.name])) if dataclasses.is_dataclass(t)]
            if subs:
                todo.extend(subs)
            elif f.name != "source" and not f.metadata.get("doc"):
                undocumented.append(f"{cls.__name__}.{f.name}")
    assert not undocumented, f"fields without a doc= (they show up blank in docs/configuration.md): {undocumented}"


def test_dof_4_without_heave_parameters_names_plant_and_model(tmp_path: Path) -> None:
    found = problems(tmp_path, "controller:\n  kind: pid\ndof: 4\n")
    assert len(found) == 2, found
    for line, where in zip(found, ("plant", "model")):
        assert_problem(line, tmp_path / "bad.yaml", 3, f"{where}.mz", "missing mz, Zww, buoyancy_n", "dof 4 needs")


def test_dof_4_with_heave_parameters_loads(tmp_path: Path) -> None:
    (tmp_path / "ok.yaml").write_text(f"dof: 4\n{HEAVE_PLANT}  initial: {{z: 2, w: 0.1}}\n{HEAVE_MODEL}")
    cfg = load(tmp_path / "ok.yaml")
    assert cfg.dof == 4 and (cfg.plant.mz, cfg.plant.Zw, cfg.plant.Zww, cfg.plant.buoyancy_n) == (10, 0, 69, 0.6)
    assert (cfg.plant.initial.z, cfg.plant.initial.w) == (2, 0.1) and cfg.model.mz == 10
    assert config.Config().dof == 3 and config.Config().plant.mz is None  # 3-DOF: no heave, none needed
