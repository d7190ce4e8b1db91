"""The Foxglove layout for mintraj flights (`mintraj layout > mintraj.json`).

Built with foxglove-sdk's layout types (``foxglove.layouts``); import the file in Foxglove
(Layouts, Import from file). Panels: the 3-D view in ``world`` (plan path and scene,
obstacles, vehicle arrow, flown trail, the frame tree), the tracking error against time,
position and setpoints against time (north, east, down), the flight phase and vehicle
mode as state transitions, and the event log. Topic names come from logs/topics.py.
"""

from __future__ import annotations

from typing import Any

from logs import topics as T


def layout() -> Any:
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(title="Flight (world: ENU)", config=fl.ThreeDeeConfig(
        follow_tf=T.FRAME_WORLD_ENU, follow_mode="follow-none",
        topics={
            T.SCENE_PLAN.name: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            T.SCENE_VEHICLE.name: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            T.SCENE_TRAIL.name: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            T.VEHICLE_POSE.name: fl.BaseRendererPoseTopicSettings(visible=False),
            T.PLAN_PATH.name: fl.BaseRendererPosesTopicSettings(visible=False),
        },
        layers={"grid": fl.BaseRendererGridLayerSettings(frame_id=T.FRAME_LOCAL_NED)}))

    def series(path: str, label: str) -> Any:
        return fl.PlotSeries(value=path, label=label)

    error = fl.PlotPanel(title="Tracking error (m)", config=fl.PlotConfig(paths=[
        series(f"{T.TRACKING_ERROR.name}.error_norm_m", "|error|"),
        series(f"{T.TRACKING_ERROR.name}.error_ned_m[0]", "north"),
        series(f"{T.TRACKING_ERROR.name}.error_ned_m[1]", "east"),
        series(f"{T.TRACKING_ERROR.name}.error_ned_m[2]", "down"),
    ]))
    position = fl.PlotPanel(title="Position and setpoints (local NED, m)", config=fl.PlotConfig(
        paths=[p for i, (axis, field) in enumerate((("north", "x"), ("east", "y"),
                                                    ("down", "z")))
               for p in (series(f"{T.LOCAL_POSITION.name}.position_ned_m[{i}]", axis),
                         series(f'{T.SETPOINT.name}{{direction=="tx"}}.{field}',
                                f"{axis} setpoint"))]))
    states = fl.StateTransitionsPanel(title="Phase and mode", config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=f"{T.PHASE.name}.phase", label="phase"),
               fl.StateTransitionsSeries(value=f"{T.MODE.name}.text", label="mode")]))
    events = fl.LogPanel(title="Events", config=fl.LogConfig(topic_to_render=T.EVENTS.name))

    def item(content: Any, proportion: float = 1.0) -> Any:
        return fl.SplitItem(proportion=proportion, content=content)

    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        item(three_d, 3.0),
        item(fl.SplitContainer(direction="column", items=[
            item(error), item(position), item(states, 0.6), item(events, 0.8)]), 2.0),
    ]))


def layout_json() -> str:
    """The layout as Foxglove's layout JSON."""
    return str(layout().to_json())
