"""The Foxglove layout for a run, live (``--live``) or from its MCAP file: docs/foxglove_layout.json.

Panels: a 3D view from above (the vehicle's pose ``/pose_foxglove`` as an arrow on the mission's
path ``/reference_path``, in the ``ned`` frame under ``map``: ``/tf``), the tracking error
(``/tracking_error``: measured; ``.true`` where the log has it, offline runs), the forces
(``/tau`` applied and commanded), the failsafe state (``/failsafe.to`` at each transition,
``/setpoint.tracking``: the controller's output sent, ``/nn.hold``), the estimated water current
(``/current``: speed, north and east, uncertainty, down in 4-DOF; runs with ``controller.current``) and the
service's log (``/log``). The live view and the file carry the same topics and schemas, so the one layout
works on both.

Made with the Foxglove SDK's own layout model (``foxglove.layouts``, the ``live`` extra)::

    python -m auvftc.service.io.foxglove_layout > docs/foxglove_layout.json
"""

from __future__ import annotations

import json
from typing import Any

NED_AXES = (("x", "x [m]"), ("y", "y [m]"), ("psi", "psi [rad]"))
WRENCH = (("x", "X [N]"), ("y", "Y [N]"), ("n", "N [N m]"))


def layout() -> Any:
    """The layout (a ``foxglove.layouts.Layout``; ``.to_json()`` is the file)."""
    import foxglove.layouts as fl

    def plot(title: str, series: list[tuple[str, str, str | None]]) -> Any:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=value, label=label, line_style=style, timestamp_method="receiveTime")
                   for value, label, style in series],
            show_legend=True, legend_display="top", is_synced=True))

    three_d = fl.ThreeDeePanel(title="pose on the mission path (NED, from above)", config=fl.ThreeDeeConfig(
        follow_tf="map", fixed_frame="map", follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=40.0, target=(0.0, 0.0, 0.0)),
        topics={
            "/pose_foxglove": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#1f77b4",
                                                               arrow_scale=(1.0, 0.3, 0.3)),
            "/reference_path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.08,
                                                                 gradient=("#9a9a9a", "#9a9a9a")),
        },
        layers={"grid": fl.BaseRendererGridLayerSettings(visible=True, frame_id="map", size=40.0,
                                                         divisions=40)}))
    error = plot("tracking error (measured; true: offline runs)",
                 [(f"/tracking_error.{k}", f"{label} measured", None) for k, label in NED_AXES]
                 + [(f"/tracking_error.true.{k}", f"{label} true", "dashed") for k, label in NED_AXES])
    forces = plot("forces (applied; commanded dashed)",
                  [(f"/tau.applied.{k}", label, None) for k, label in WRENCH]
                  + [(f"/tau.commanded.{k}", f"{label} commanded", "dashed") for k, label in WRENCH])
    failsafe = fl.StateTransitionsPanel(title="failsafe state", config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value="/failsafe.to", label="failsafe state", timestamp_method="receiveTime"),
               fl.StateTransitionsSeries(value="/setpoint.tracking", label="controller output sent",
                                         timestamp_method="receiveTime"),
               fl.StateTransitionsSeries(value="/nn.hold", label="controller held", timestamp_method="receiveTime")],
        is_synced=True, show_legend=True))
    water = plot("estimated current [m/s] (controller.current)",
                 [("/current.speed", "speed", None), ("/current.north", "north", "dashed"),
                  ("/current.east", "east", "dashed"), ("/current.uncertainty", "uncertainty", "dotted"),
                  ("/current.down", "down (dof 4)", "dashed")])
    log = fl.LogPanel(title="service log", config=fl.LogConfig(topic_to_render="/log"))
    column = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=error), fl.SplitItem(proportion=2, content=forces),
        fl.SplitItem(proportion=1, content=failsafe), fl.SplitItem(proportion=1, content=log)])
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=1, content=water)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=left), fl.SplitItem(proportion=1, content=column)]))


def main() -> int:
    print(json.dumps(json.loads(layout().to_json()), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
