"""The default viewer layout of a recording (made for a 1600 x 1000 window).

Left: a chase camera over a top-down camera, both following the car (they track a
Pinhole posed from the run, see cameras.py), and a tab group (events first, then the
task's verdict, the event log, the NMPC and wheel diagnostics). Middle and right: the
five time series of the paper's Fig. 3 (speed, sideslip, yaw rate; steering, throttle)
on one shared time axis, and the phase plane. The viewer's own side panels start collapsed.

Legends are off (they covered a third of each plot): each view's title names its lines
and their colours, which are fixed in common.SERIES. Plot backgrounds are white in both
viewer themes, so the black "measured" lines stay visible.
"""

from __future__ import annotations

from drift_testbed.viz.rerun.common import (
    CHASE_CAMERA,
    CORNER_COLORS,
    EVENT_LIST,
    SLIP_SERIES,
    TIMELINE,
    TOP_CAMERA,
    VERDICT,
)
from drift_testbed.viz.rerun.phase import VIEW_BOUNDS

WHITE = (255, 255, 255)
SKY = (205, 218, 232)  # 3D background (seen above the horizon of the chase camera)
COLOR_NAMES = {(70, 130, 230): "blue", (40, 170, 90): "green", (230, 80, 30): "orange",
               (150, 60, 190): "purple"}
# (title, origin) of the stacked time series (paper Fig. 3)
MAIN_SERIES = [
    ("speed [m/s]: V black, V_ref orange", "timeseries/speed"),
    ("sideslip [rad]: beta black, beta_ref orange", "timeseries/sideslip"),
    ("yaw rate [rad/s]: r black, r_eq orange, lambda r_ss,max (activation) purple",
     "timeseries/yaw_rate"),
    ("steering wheel [rad]: driver blue, applied orange", "timeseries/steering_wheel"),
    ("throttle [%]: driver blue, applied orange", "timeseries/throttle"),
]
DIAGNOSTIC_SERIES = [
    ("road-wheel angle [rad]", "timeseries/road_wheel_angle"),
    ("mode: 0 driver, 1 active, 2 handover", "timeseries/mode"),
    ("NMPC time [ms]: solve black, preparation blue, feedback orange", "timeseries/nmpc_time"),
    ("QP iterations black; failed QPs red (none drawn if none failed)", "timeseries/nmpc_qp"),
    ("log10(NMPC cost)", "timeseries/nmpc_cost"),
]
WHEEL_TITLES = {"timeseries/wheel_slip_ratio": "wheel slip ratio [-]",
                "timeseries/wheel_slip_angle": "wheel slip angle [rad]",
                "timeseries/wheel_load": "wheel load [N]"}


def wheel_legend(wheels) -> str:
    colors = CORNER_COLORS * (len(wheels) // len(CORNER_COLORS) + 1)
    return ", ".join(f"{w} {COLOR_NAMES.get(c, '')}".strip() for w, c in zip(wheels, colors,
                                                                              strict=False))


def blueprint(wheels=("fl", "fr", "rl", "rr")):
    """The default blueprint; `wheels`: the plant's wheel names (empty: no wheel views)."""
    import rerun.blueprint as rrb

    def ts(name, origin):
        return rrb.TimeSeriesView(
            name=name, origin=origin,
            plot_legend=rrb.PlotLegend(visible=False),
            # one time axis for all: the cursor lines up across the stacked plots
            axis_x=rrb.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal),
            background=rrb.archetypes.PlotBackground(color=WHITE, show_grid=True),
        )

    chase = rrb.Spatial3DView(
        name="chase camera: behind the car, along its velocity", origin="world",
        background=SKY,
        # the ground grid is logged geometry (world/ground_grid, 10 m)
        line_grid=rrb.archetypes.LineGrid3D(visible=False),
        eye_controls=rrb.archetypes.EyeControls3D(tracking_entity=CHASE_CAMERA))
    top = rrb.Spatial3DView(
        name="from above, north up, grid 10 m", origin="world", background=SKY,
        line_grid=rrb.archetypes.LineGrid3D(visible=False),
        eye_controls=rrb.archetypes.EyeControls3D(tracking_entity=TOP_CAMERA))
    (x0, x1), (y0, y1) = VIEW_BOUNDS
    phase = rrb.Spatial2DView(
        name="phase plane beta-r: state black, target green, activation purple",
        origin="phase_plane", background=WHITE,
        visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1]))
    event_list = rrb.TextDocumentView(name="events", origin=EVENT_LIST)
    verdict = rrb.TextDocumentView(name="verdict", origin=VERDICT)
    log = rrb.TextLogView(
        name="event log", origin="events",
        columns=rrb.TextLogColumns(
            timeline_columns=[rrb.encodings.TimelineColumn(TIMELINE)],
            text_log_columns=[rrb.encodings.TextLogColumn("LogLevel"),
                              rrb.encodings.TextLogColumn("Body"),
                              rrb.encodings.TextLogColumn("EntityPath", visible=False)]))
    tabs = [event_list, verdict, log] + [ts(n, o) for n, o in DIAGNOSTIC_SERIES]
    if wheels:
        legend = wheel_legend(wheels)
        tabs += [ts(f"{WHEEL_TITLES[g]}: {legend}", g) for g, _f, _u in SLIP_SERIES]
    main = [ts(n, o) for n, o in MAIN_SERIES]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                chase,
                rrb.Horizontal(top, rrb.Tabs(*tabs, active_tab=0)),
                row_shares=[11, 9],
            ),
            # at most three plots a column: a plot area of ~250 px gives y ticks at every
            # 0.1 of a decade (the viewer's y grid is decimal only)
            rrb.Vertical(*main[:3]),
            rrb.Vertical(*main[3:], phase),
            column_shares=[8, 6, 6],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def views(bp) -> list:
    """Every view of a blueprint, depth first (for structural tests and docs)."""
    out, stack = [], [bp.root_container]
    while stack:
        node = stack.pop(0)
        if hasattr(node, "origin"):
            out.append(node)
        else:
            stack[:0] = list(node.contents)
    return out


def tracked_entities(bp) -> list[str]:
    """Entity paths that the blueprint's 3D views track."""
    out = []
    for v in views(bp):
        eye = v.properties.get("EyeControls3D")
        if eye is not None and eye.tracking_entity is not None:
            out += [str(e) for e in eye.tracking_entity.as_arrow_array().to_pylist()]
    return out
