"""``auvftc log ...`` as a real subprocess on logs written by the recorder."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers import example_tick, wait_until
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import procs
from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.io import topics
from auvftc.service.io.recorder import Recorder
from auvftc.tools import metrics
from auvftc.tools.logs import logread

T0 = 2_000_000_000
OFFSET = 1_700_000_000_000_000_000  # service clock -> Unix time


def log(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, "-m", "auvftc", "log", *map(str, args)],
                       capture_output=True, text=True, timeout=120)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def _write_run(path: Path, kind: str, ticks: int = 1500) -> list[tuple[int, bytes]]:
    """A control run with failsafe, loop, truth and raw MAVLink; returns the raw frames."""
    cfg = replace(Config(), **{"controller.kind": kind})
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
    frames = []
    gain = 1.0 if kind == "paper" else 3.0
    with Recorder(cfg.recorder, cfg, path=path, synchronous=True, unix_offset_ns=OFFSET) as rec:
        for i in range(ticks):
            t_ns = T0 + i * 20_000_000
            tick = example_tick(i * 0.02)
            tick.e = tick.e * gain
            rec.write_tick(tick, t_ns, limits=(60.0, 60.0, 15.0))
            rec.write("/loop", t_ns, topics.loop_message(i, t_ns, 0.1 * (i % 10), 850.0))
            # the truth is the pose that has this (scaled) tracking error: the score uses it
            rec.write("/truth", t_ns, topics.truth_message(i * 0.02, tick.eta_d + tick.e, tick.nu_hat + 0.01))
            if i % 10 == 0:
                msg = mavlink.MAVLink_manual_control_message(1, i % 1000, 0, 500, 0, 0)
                frames.append((t_ns, msg.pack(mav)))
                rec.write_raw("out", t_ns, frames[-1][1], msg.id, 255, 191)
            if i % 50 == 0:
                msg = mavlink.MAVLink_heartbeat_message(12, 8, 0, 19, 4, 3)
                frames.append((t_ns + 1, msg.pack(mav)))
                rec.write_raw("in", t_ns + 1, frames[-1][1], msg.id, 1, 1)
        rec.write("/failsafe", T0 + 10**9, topics.failsafe_message("ok", "hold", "pose timeout"))
    return frames


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("logs")
    frames = _write_run(d / "paper.mcap", "paper")
    _write_run(d / "pid.mcap", "pid")
    return {"dir": d, "paper": d / "paper.mcap", "pid": d / "pid.mcap", "frames": frames}


def test_info(runs: dict) -> None:
    d = json.loads(log("info", runs["paper"], "--json").stdout)
    ch = {c["topic"]: c for c in d["channels"]}
    assert d["finished"] and ch["/tracking_error"]["count"] == 1500
    assert ch["/tracking_error"]["rate_hz"] == pytest.approx(50.0)
    assert ch["/mavlink/out"]["count"] == 150 and ch["/tracking_error"]["gaps"] == 0
    assert len(d["metadata"]["config"]["config_hash"]) == 64
    assert "/tracking_error" in log("info", runs["paper"]).stdout


def test_summary_json_equals_the_library(runs: dict) -> None:
    got = json.loads(log("summary", runs["paper"], "--json", "--steady-from", "10").stdout)
    want = metrics.summarize(logread.scan(runs["paper"]), steady_from_s=10.0)
    assert got == json.loads(json.dumps(want))
    assert got["failsafe_events"]["count"] == 1 and got["loop"]["missed_deadlines"] == 0
    assert got["observer_rmse"] == pytest.approx({"u": 0.01, "v": 0.01, "r": 0.01})
    text = log("summary", runs["paper"]).stdout
    assert "rmse" in text and "pose timeout" in text


def test_plot_writes_pngs(runs: dict, tmp_path: Path) -> None:
    d = json.loads(log("plot", runs["paper"], "--out", tmp_path / "png", "--json").stdout)
    names = {Path(p).name for p in d["plots"]}
    assert names == {"xy.png", "pose.png", "errors.png", "errors_steady.png", "observer.png", "tau.png",
                     "tau_steady.png", "loop.png"}
    for p in d["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plots_show_the_reference_under_the_track_and_say_which_error(runs: dict) -> None:
    from auvftc.tools.logs import plots, runseries

    rs = runseries.run_series(logread.scan(runs["paper"]))
    figs = plots.figures(rs, "paper")
    try:
        lines = {ln.get_label(): ln for ln in figs["xy.png"].axes[0].get_lines()}
        assert {"reference", "vehicle (measured)", "start", "end"} <= set(lines)
        ref, track = lines["reference"], lines["vehicle (measured)"]
        # a wide band under a thin track: where they coincide, both are seen
        assert ref.get_zorder() < track.get_zorder() and ref.get_linewidth() >= 3 * track.get_linewidth()
        assert list(lines["start"].get_xydata()[0]) == [rs.eta[0, 1], rs.eta[0, 0]]
        assert list(lines["end"].get_xydata()[0]) == [rs.eta[-1, 1], rs.eta[-1, 0]]
        # the error plots say which error they show: this log's truth is in another frame (no
        # /origin), so it is scored by the measured error; with the true one, both are shown
        fig = figs["errors.png"]
        assert "(measured error = pose - reference)" in fig._suptitle.get_text()
        assert [ln.get_label() for ln in fig.axes[0].get_lines() if not ln.get_label().startswith("_")] == [
            "measured (the pose the controller saw)"]
        assert fig.axes[0].get_title(loc="right").startswith("measured RMSE ")
        truth = dataclasses.replace(rs, e_true=rs.e_measured / 2, e=rs.e_measured / 2)
        for name, fig in plots.figures(truth, "paper").items():
            if name.startswith("errors"):
                assert "(true error = pose - reference)" in fig._suptitle.get_text()
                assert [ln.get_label() for ln in fig.axes[0].get_lines()[:2]] == [
                    "measured (the pose the controller saw)", "true (the plant's pose)"]
                assert fig.axes[0].get_title(loc="right").startswith("true RMSE ")
        # no legend over the data: every legend is the figure's, clear of every axes
        for name, fig in figs.items():
            plots.layout(fig).canvas.draw()
            renderer = fig.canvas.get_renderer()
            assert not any(ax.get_legend() for ax in fig.axes), name
            for legend in fig.legends:
                box = legend.get_window_extent(renderer)
                assert not any(box.overlaps(ax.get_window_extent(renderer)) for ax in fig.axes), name
        assert {"xy.png", "pose.png", "errors.png", "tau.png", "tau_steady.png"} <= {
            n for n, f in figs.items() if f.legends}
    finally:
        plots._pyplot().close("all")


def test_export_csv_and_ndjson(runs: dict, tmp_path: Path) -> None:
    log("export", runs["paper"], "--topic", "/tau", "--format", "csv", "--out", tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].split(",")[:3] == ["log_time_ns", "t", "commanded.x"]
    assert len(lines) == 1501
    out = log("export", runs["paper"], "--topic", "/failsafe", "--format", "ndjson").stdout
    (row,) = [json.loads(x) for x in out.splitlines()]
    assert row["reason"] == "pose timeout" and row["log_time_ns"] == T0 + 10**9 + OFFSET
    p = log("export", runs["paper"], "--topic", "/nope", check=False)
    assert p.returncode == 2 and "no topic '/nope'" in p.stderr


def test_tlog_parses_with_pymavlink(runs: dict, tmp_path: Path) -> None:
    out = tmp_path / "run.tlog"
    d = json.loads(log("tlog", runs["paper"], "--out", out, "--json").stdout)
    assert d["frames"] == len(runs["frames"]) and d["unix_time"]
    conn = mavutil.mavlink_connection(str(out))
    got = []
    while (m := conn.recv_match()) is not None:
        got.append((m.get_type(), round(m._timestamp * 1e6)))
    want = [("HEARTBEAT" if frame[7] == 0 else "MANUAL_CONTROL", (t_ns + OFFSET) // 1000)
            for t_ns, frame in sorted(runs["frames"])]  # frame[7]: MAVLink 2 msgid low byte
    assert got == want


def test_compare_table_and_overlay(runs: dict, tmp_path: Path) -> None:
    d = json.loads(log("compare", runs["paper"], runs["pid"], "--out", tmp_path, "--json").stdout)
    assert [r["label"] for r in d["runs"]] == ["paper", "pid"]
    assert d["runs"][1]["rmse"]["x"] == pytest.approx(3 * d["runs"][0]["rmse"]["x"])
    assert Path(d["plot"]).is_file()
    text = log("compare", runs["paper"], runs["pid"]).stdout
    assert "method" in text and "paper" in text and "pid" in text


def test_yaw_scores_the_true_steady_tracking_and_the_yaw_rate_error(runs: dict) -> None:
    """``auvftc log yaw``: over the steady window, the true position and heading RMSE (``/truth``
    against ``/reference``) and the yaw-rate error r - r_d; the same figures as text."""
    d = json.loads(log("yaw", runs["pid"], "--steady-from", "5", "--json").stdout)
    assert d["ticks_steady"] == 1500 - 250  # the first 5 s of 50 Hz ticks are outside the window
    assert d["position_rmse_m"] == pytest.approx(0.03, rel=1e-6)  # |e| = 3 x 0.01 m on every tick
    assert d["heading_rmse_deg"] == pytest.approx(math.degrees(0.006), rel=1e-6)
    assert d["yaw_rate"]["rms"] == pytest.approx(0.01, rel=1e-6)  # true r = 0.1 + 0.01, r_d = 0.1
    assert d["yaw_rate"]["peak_to_peak"] == pytest.approx(0.0, abs=1e-9)
    assert d["measured"]["position_rmse_m"] == pytest.approx(0.03, rel=1e-6)
    assert "true      position RMSE 0.0300 m" in log("yaw", runs["pid"], "--steady-from", "5").stdout


def test_check_recover_of_a_cut_file(runs: dict, tmp_path: Path) -> None:
    assert json.loads(log("check", runs["paper"], "--json").stdout)["ok"]
    cut = tmp_path / "cut.mcap"
    data = runs["paper"].read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    p = log("check", cut, "--json", check=False)
    assert p.returncode == 1 and not json.loads(p.stdout)["finished"]
    d = json.loads(log("recover", cut, tmp_path / "fixed.mcap", "--json").stdout)
    assert 0 < d["messages"] < logread.info(logread.scan(runs["paper"]))["messages"]
    assert log("check", tmp_path / "fixed.mcap").returncode == 0


def test_summary_of_a_cut_file_warns_and_fails(runs: dict, tmp_path: Path) -> None:
    """The metrics of the readable part, flagged as such: a warning, exit 1 (as ``check``)."""
    cut = tmp_path / "cut.mcap"
    data = runs["paper"].read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    p = log("summary", cut, "--json", check=False)
    assert p.returncode == 1
    m = json.loads(p.stdout)
    assert m["finished"] is False and "writer stopped before finish" in m["truncated"]
    assert 0 < m["ticks"] < 1500
    (warning,) = p.stderr.strip().splitlines()
    assert warning.startswith(f"auvftc log: warning: {cut} is unfinished (") and "log recover" in warning
    assert "finished" not in json.loads(log("summary", runs["paper"], "--json").stdout)


def test_bad_file_is_a_one_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_text("not mcap")
    for action in ("info", "summary", "check"):
        p = log(action, bad, check=False)
        assert p.returncode == 2 and p.stdout == ""
        assert p.stderr.count("\n") == 1 and "not an MCAP file" in p.stderr
    p = log("summary", tmp_path / "missing.mcap", check=False)
    assert p.returncode == 2 and "cannot open" in p.stderr


WRITER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[2])  # tests/: helpers
    from helpers import example_tick
    from auvftc.schema import RecorderConfig
    from auvftc.service.io import topics
    from auvftc.service.io.recorder import Recorder

    rec = Recorder(RecorderConfig(flush_interval_s=1.0), path=sys.argv[1],
                   unix_offset_ns=time.time_ns() - time.monotonic_ns())
    i = 0
    t_next = time.monotonic_ns()
    while True:
        t_ns = time.monotonic_ns()
        rec.write_tick(example_tick(i * 0.02), t_ns)
        rec.write("/loop", t_ns, topics.loop_message(i, t_next, 0.0, 100.0))
        print(t_ns, flush=True)  # the tick is with the recorder
        i += 1
        t_next += 20_000_000
        time.sleep(max(0.0, (t_next - time.monotonic_ns()) / 1e9))
""")


def _finished(path: Path) -> bool:
    """The file has its summary (False while it is being written)."""
    try:
        return logread.scan(path).finished
    except Exception:
        return False


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    """SIGKILL of the writing process: the recorder process reads the hand-off to its end and
    finishes the file, so it is valid as it is (no recover needed), with nothing lost before
    the cut and at most a second at the end."""
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    path = tmp_path / "killed.mcap"
    proc = procs.spawn([sys.executable, str(script), str(path), str(Path(__file__).resolve().parents[1])],
                       stdout=subprocess.PIPE, text=True)
    try:
        # the writer's own clock: kill once it has logged 3.5 s (mid-way between two flushes)
        t_first = last_tick_ns = int(proc.stdout.readline())
        while last_tick_ns < t_first + 3_500_000_000:
            last_tick_ns = int(proc.stdout.readline())
        os.kill(proc.pid, signal.SIGKILL)
        last_tick_ns = max([last_tick_ns, *(int(line) for line in proc.stdout.read().split())])
    finally:
        proc.wait(timeout=10)
    # the recorder process (a child of the killed one) finishes on its own, within moments
    wait_until(lambda: _finished(path), timeout=20.0, what="the recorder process to finish the file")
    assert log("check", path, check=False).returncode == 0
    s = logread.scan(path)
    ticks = logread.series(s, "/loop")["tick"]
    assert np.array_equal(ticks, np.arange(len(ticks)))  # nothing missing before the cut
    offset = int(s.metadata["run"]["control_offset_ns"])  # log time = the writer's clock + this (Unix time)
    lost_s = (last_tick_ns + offset - int(logread.series(s, "/tracking_error")["log_time_ns"].max())) / 1e9
    assert 0 <= lost_s <= 1.0, f"lost the last {lost_s:.2f} s"
    assert s.count("/tracking_error") == len(ticks)


def test_progress_only_when_stdout_is_a_terminal(runs: dict, tmp_path: Path) -> None:
    """On a terminal, long reads show a progress line on stderr; piped output stays clean."""
    import pty

    src = runs["paper"]
    primary, secondary = pty.openpty()
    try:
        p = subprocess.run([sys.executable, "-m", "auvftc", "log", "recover", str(src), str(tmp_path / "a.mcap")],
                           stdout=secondary, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(secondary)
        os.close(primary)
    assert p.returncode == 0 and "reading" in p.stderr and "%" in p.stderr
    piped = log("recover", src, tmp_path / "b.mcap")
    assert "reading" not in piped.stderr
