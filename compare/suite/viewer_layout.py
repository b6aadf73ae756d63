"""The default blueprint of a recording: what the rerun viewer shows when it opens one.

A person opens a recording to ask "where and how does this engine depart from the exact
motion?". So every page has the same few wide views, each with the sources overlaid and
the reference in it:

- left (three quarters of the width): x with the plate's x_b, the error x - x_ref, the
  relative velocity, the friction over F_s, and the stick / slide lanes;
- right: the 2D scene (the reference drawn as an outline, the runs as ghost blocks), the
  event log, and the scenario's parameters.

The first tab, open by default, holds the reference and each engine's headline run
(`compare.engine_runs.headline`); then one tab per engine variant holds all its runs
(modes, profiles, steps), so every run of the recording is one click away. The top plot
carries the legend (a source has one colour in every view), in its top-right corner over
an empty stretch of time: the time axes run `LEGEND_ROOM` past the end of the data.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["EVENTS_LEGEND", "LEGEND_ROOM", "PHASE_COLORS", "blueprint", "row_shares"]

#: The time axis shows (1 + LEGEND_ROOM) times the simulated time, so that the legend in
#: the top-right corner covers no data: 0.35 leaves 26 % of a plot's width (~280 px of a
#: 1100 px plot) for names like "mujoco-contact · switch · tuned · 1e-5 s".
LEGEND_ROOM = 0.35
#: Row shares of the left column, in units of ~100 px of a 1080 px screen: what each view
#: needs, title bar included (measured in the viewer: a legend entry takes ~28 px, a lane
#: and its label ~40 px, a plot reads from ~90 px). A page of the reference and seven
#: headline runs (8 lanes, 10 legend entries) thus shows every lane and entry. Beyond
#: MAX_SHOWN sources (an engine's tab with all its runs) the lanes and the legend stop
#: growing, so the plots keep their height; the view's maximise button shows them all.
LANE_SHARE, LANES_BASE = 0.4, 0.45
LEGEND_ENTRY_SHARE, X_PLOT_BASE, X_PLOT_MIN = 0.28, 0.5, 2.3
PLOT_SHARE = 0.9
MAX_SHOWN = 9
#: The colours of the stick / slide lanes (the recording's phase states).
PHASE_COLORS = {"stick": 0x2E7D32FF, "slide+": 0x1565C0FF, "slide-": 0xC62828FF}
#: The legend's name for every source's event markers (one entry for them all).
EVENTS_LEGEND = "events: ▲ slip · ● stick · ◆ reversal"


def blueprint(
    reference: str,
    pages: Sequence[tuple[str, Sequence[str]]],
    t_end: float,
    scene_x: tuple[float, float],
) -> rrb.Blueprint:
    """The recording's default blueprint.

    Parameters
    ----------
    reference : str
        The reference's entity root (its series are overlaid on every page).
    pages : sequence of (name, sources)
        One tab each, in order (the first is open): its name and the entity roots of the
        runs it shows beside the reference.
    t_end : float
        The simulated time [s].
    scene_x : (float, float)
        The x range of the 2D scene [x_s].
    """
    tabs = [
        _page(name, [reference, *sources], reference, t_end, scene_x) for name, sources in pages
    ]
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=0),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def row_shares(sources: int) -> list[float]:
    """The left column's row shares for a page of ``sources`` (the reference included):
    x (its legend lists every source, the plate and the events), the error, the relative
    velocity, the friction, and one stick / slide lane per source."""
    shown = min(sources, MAX_SHOWN)
    x_plot = max(X_PLOT_MIN, X_PLOT_BASE + LEGEND_ENTRY_SHARE * (shown + 2))
    return [x_plot, PLOT_SHARE, PLOT_SHARE, PLOT_SHARE, LANES_BASE + LANE_SHARE * shown]


def _page(
    name: str,
    sources: Sequence[str],
    reference: str,
    t_end: float,
    scene_x: tuple[float, float],
) -> rrb.Horizontal:
    axis = rrb.TimeAxis(
        view_range=rr.TimeRange(
            start=rr.TimeRangeBoundary.absolute(seconds=0.0),
            end=rr.TimeRangeBoundary.absolute(seconds=(1 + LEGEND_ROOM) * t_end),
        )
    )

    def plot(title: str, leaf: str, *extra: str, legend: bool = False) -> rrb.TimeSeriesView:
        contents = [f"/{source}/{leaf}" for source in sources] + list(extra)
        return rrb.TimeSeriesView(
            name=title,
            contents=contents,
            axis_x=axis,
            plot_legend=rrb.PlotLegend("RightTop", visible=legend),
            defaults=[rr.SeriesPoints.from_fields(names=[EVENTS_LEGEND])],
        )

    plots = rrb.Vertical(
        plot(
            "x [x_s], with the plate's x_b",
            "x",
            f"/{reference}/x_b",
            *(f"/{source}/events" for source in sources),
            legend=True,
        ),
        plot("x - x_ref [x_s]", "err_x"),
        plot("v - v_b [x_s omega]", "v_rel"),
        plot("friction [F_s]", "friction"),
        rrb.StateTimelineView(
            name="stick / slide",
            contents=[f"/{s}/phase" for s in sources],
            defaults=[
                rr.StateConfiguration(
                    values=list(PHASE_COLORS),
                    colors=np.array(list(PHASE_COLORS.values()), dtype=np.uint32),
                )
            ],
        ),
        row_shares=row_shares(len(sources)),
    )
    side = rrb.Vertical(
        rrb.Spatial2DView(
            name="scene",
            contents=[f"/{s}/scene/**" for s in sources],
            visual_bounds=rrb.VisualBounds2D(x_range=scene_x, y_range=(-1.5, 2.5)),
        ),
        rrb.TextLogView(name="events", contents=[f"/{s}/log" for s in sources]),
        rrb.TextDocumentView(name="scenario", origin="/scenario"),
        row_shares=[2, 3, 2],
    )
    return rrb.Horizontal(plots, side, column_shares=[3, 1], name=name)
