"""The report's figures, drawn with matplotlib's Agg canvas (no display, no pyplot state).

The paper's Figs. 3, 4, 6, 7 and 8 reproduced from the exact reference and the closed forms
of `reference.maps`; the exact solution of a scenario alone; each engine's headline run on
the reference (the whole run, a zoom where the error is largest, the error over time);
error against dt; cost against accuracy with the Pareto front. Each is a `Figure` holding
a PNG as base64 text, so the page that inlines it stands alone.
"""

from __future__ import annotations

import base64
import io
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure as MplFigure
from matplotlib.lines import Line2D
from PIL import Image

from engines import REGISTRY
from reference import Scenario, Solution, Trajectory, solve
from reference.maps import REGION_NAMES, f0, g0, region

from ..engine_runs import EngineRun, headline, seconds
from ..metrics import spectrum
from .decision import ERROR_METRIC, pareto_front

if TYPE_CHECKING:
    from .suite_file import SuiteScenario

__all__ = [
    "Figure",
    "cost_accuracy_figure",
    "error_vs_dt_figure",
    "paper_figures",
    "reference_figure",
    "scenario_figures",
]

#: Resolution of every figure: sharp on a laptop screen at the page's width.
DPI = 80
#: Samples of the wiper reference for Figs. 6-8: 2^17 over one surface period (1.38 s), so
#: dt ~ 1e-5 s resolves the natural period (9.6 ms) a thousandfold.
PAPER_SAMPLES = 2**17
#: Natural periods on each side of the largest error in the zoomed overlay: enough to see
#: a stick-slip cycle or two, few enough to tell the lines apart.
ZOOM_PERIODS = 2.0
#: Stretches of the error's upper envelope: about one per pixel column of its panel.
ENVELOPE_BINS = 400
#: The reference drawn over the engines: thin and dark, so the engine beneath shows.
REFERENCE_STYLE: dict[str, Any] = {"color": "black", "lw": 0.9, "ls": (0, (4, 2)), "zorder": 5}
#: The reference under a whole run: a wide grey band beneath the engine's line, which shows
#: where the two part (dashes over many cycles are noise to the eye, the zoom beside it
#: compares them, and they weigh ~10 % of a page's figures as PNG).
WHOLE_RUN_REFERENCE_STYLE: dict[str, Any] = {"color": "0.6", "lw": 3.2, "zorder": 1}
#: The engines' line colours in the headline figure: matplotlib's cycle but its grey (C7),
#: which vanishes on that band.
RUN_COLOURS = tuple(f"C{k}" for k in range(10) if k != 7)
#: Marker of each friction mode in the cost-accuracy chart.
MODE_MARKERS = {"native": "*", "switch": "o", "kinetic": "s", "static": "^"}


@dataclass(frozen=True)
class Figure:
    """A rendered figure: title, caption and the PNG as base64 text."""

    title: str
    caption: str
    png: str


def _render(fig: MplFigure, title: str, caption: str) -> Figure:
    """``fig`` as a palette PNG: line plots hold a few dozen colours, so 128 lose nothing
    visible and keep the page a quarter of the size of full-colour PNGs."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    image = Image.open(buf).convert("RGB").quantize(colors=128)
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=True)
    return Figure(title, caption, base64.b64encode(out.getvalue()).decode("ascii"))


# --- the paper's figures, from the reference -----------------------------------------------


def paper_figures() -> list[Figure]:
    """Figs. 3, 4, 6, 7 and 8 of the paper, from `reference.maps` and the exact solver."""
    wiper = Scenario.wiper()
    sol = solve(wiper, wiper.period_b)
    traj = sol.sample(np.linspace(0.0, wiper.period_b, PAPER_SAMPLES, endpoint=False))
    return [_fig3(), _fig4(), _fig6(traj), _fig7(traj), _fig8(traj)]


def _fig3() -> Figure:
    fig = MplFigure(layout="constrained", figsize=(6, 4))
    ax = fig.add_subplot()
    om = np.linspace(0.01, 3.0, 1500)
    curve = f0(om)
    ax.fill_between(
        om,
        0,
        np.minimum(curve, 10),
        color="tab:blue",
        alpha=0.25,
        label="endless sticking possible (alpha < f0)",
    )
    ax.plot(om, curve, "k", label="f0 = 1/|1 - Omega^2|  (eq. 9)")
    ax.set(xlim=(0, 3), ylim=(0, 5), xlabel="Omega", ylabel="alpha")
    ax.legend(loc="upper right")
    return _render(
        fig,
        "Fig. 3: where endless sticking is possible",
        "Above the curve f0 the block must slide at some time; below it, "
        "some initial state sticks forever.",
    )


def _fig4() -> Figure:
    fig = MplFigure(layout="constrained", figsize=(11, 4.2))
    om = np.linspace(0.05, 3.0, 600)
    al = np.linspace(0.0, 5.0, 500)
    colors = ["#c6dbef", "#fdd0a2", "#d9d9d9", "#c7e9c0"]
    for i, eta in enumerate((0.85, 0.2)):
        ax = fig.add_subplot(1, 2, i + 1)
        reg = region(alpha=al[:, None], Omega=om[None, :], eta=eta)
        ax.contourf(om, al, reg, levels=[0.5, 1.5, 2.5, 3.5, 4.5], colors=colors)
        ax.plot(om, f0(om), "k", lw=1.2, label="f0 (eq. 9)")
        ax.plot(
            om,
            np.where(np.isfinite(g0(Omega=om, eta=eta)), g0(Omega=om, eta=eta), np.nan),
            "k--",
            lw=1.2,
            label="g0 (eq. 22)",
        )
        for code, name in REGION_NAMES.items():
            ax.fill_between([], [], color=colors[code - 1], label=f"{code}: {name}")
        ax.set(
            xlim=(0.05, 3),
            ylim=(0, 5),
            xlabel="Omega",
            ylabel="alpha",
            title=f"({'ab'[i]}) eta = {eta}",
        )
        ax.legend(loc="upper right", fontsize=7)
    return _render(
        fig,
        "Fig. 4: partition of the (Omega, alpha) plane",
        "Long-term responses the closed forms allow, for eta = 0.85 (regions 1 "
        "and 2 disjoint) and eta = 0.2 < eta_bar = 0.8264 (region 4 appears).",
    )


def _fig6(traj: Trajectory) -> Figure:
    s = traj.scenario
    fig = MplFigure(layout="constrained", figsize=(11, 4))
    ax, zoom = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ax.plot(traj.t, traj.x_b / s.x_s, color="0.6", label="surface x_b")
    ax.plot(traj.t, traj.x / s.x_s, "tab:blue", lw=0.8, label="block x")
    ax.plot(traj.t, traj.x_rel / s.x_s, "tab:red", lw=0.8, label="relative x - x_b")
    ax.set(xlabel="t [s]", ylabel="position [x_s]", title="(a) one surface period")
    # placed, not "best": its search over 1e5 points takes seconds and warns on stderr
    fig.legend(fontsize=8, loc="outside lower center", ncols=3)
    zoom.plot(traj.t, traj.x / s.x_s, "tab:blue", lw=0.3)
    zoom.set(xlabel="t [s]", ylabel="x [x_s]", title="(b) block position alone, magnified")
    return _render(
        fig,
        "Fig. 6: wiper blade, position over one surface period",
        "Section 5 (alpha = 111.4, Omega = 0.007, eta = 2/3): the block follows "
        "the surface with fast stick-slip oscillations superposed (b).",
    )


def _fig7(traj: Trajectory) -> Figure:
    s = traj.scenario
    v_unit = s.x_s * s.omega_n
    fig = MplFigure(layout="constrained", figsize=(11, 4))
    ax, phase = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ax.plot(traj.t, traj.v / v_unit, "tab:blue", lw=0.5, label="block v")
    ax.plot(traj.t, traj.v_b / v_unit, color="0.3", label="surface v_b")
    ax.set(xlabel="t [s]", ylabel="velocity [x_s omega]", title="(a) velocities")
    fig.legend(fontsize=8, loc="outside lower center", ncols=2)
    phase.plot(traj.x / s.x_s, traj.v / v_unit, "tab:blue", lw=0.3)
    phase.set(xlabel="x [x_s]", ylabel="v [x_s omega]", title="(b) phase trajectory")
    return _render(
        fig,
        "Fig. 7: wiper blade, velocity and phase portrait",
        "After a transient the stick-slip alternation becomes periodic with a "
        "slowly varying amplitude.",
    )


def _fig8(traj: Trajectory) -> Figure:
    s = traj.scenario
    freq, amp = spectrum(traj)
    fig = MplFigure(layout="constrained", figsize=(8, 4))
    ax = fig.add_subplot()
    keep = (freq > 0) & (freq < 5 * s.omega_n / (2 * np.pi))
    ax.semilogy(freq[keep], amp[keep] / s.x_s, "tab:blue", lw=0.7)
    ax.axvline(s.omega_b / (2 * np.pi), color="tab:green", ls=":", label="surface frequency")
    ax.axvline(s.omega_n / (2 * np.pi), color="tab:red", ls=":", label="natural frequency")
    ax.set(xlabel="frequency [Hz]", ylabel="|X(f)| [x_s]", title="spectrum of x(t)")
    ax.legend(fontsize=8, loc="upper right")
    return _render(
        fig,
        "Fig. 8: wiper blade, frequency spectrum of x(t)",
        "One surface period: the dominant peak is at the surface frequency, a "
        "second major one at the natural frequency of the mass-spring system.",
    )


def reference_figure(spec: SuiteScenario, sol: Solution) -> Figure:
    """The exact solution alone: positions and velocities, stick phases shaded."""
    s = spec.scenario
    traj = sol.sample(np.linspace(0.0, spec.t_end, 20_000))
    fig = MplFigure(layout="constrained", figsize=(11, 5.5))
    pos, vel = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    pos.plot(traj.t, traj.x_b / s.x_s, color="0.6", label="plate x_b")
    pos.plot(traj.t, traj.x / s.x_s, "tab:blue", lw=0.8, label="block x")
    pos.plot(traj.t, traj.x_rel / s.x_s, "tab:red", lw=0.8, label="x - x_b")
    v_unit = s.x_s * s.omega_n
    vel.plot(traj.t, traj.v_b / v_unit, color="0.6", label="plate v_b")
    vel.plot(traj.t, traj.v / v_unit, "tab:blue", lw=0.8, label="block v")
    for phase in sol.phases:
        if phase.kind == "stick":
            for ax in (pos, vel):
                ax.axvspan(phase.t_start, phase.t_end, color="tab:green", alpha=0.12, lw=0)
    pos.set(ylabel="position [x_s]", title=f"{spec.name}: exact reference (stick shaded)")
    vel.set(xlabel="t [s]", ylabel="velocity [x_s omega]")
    pos.legend(fontsize=8, loc="upper right")
    vel.legend(fontsize=8, loc="upper right")
    return _render(fig, f"{spec.name}: exact reference", spec.description)


# --- engines against the reference ---------------------------------------------------------


def scenario_figures(
    spec: SuiteScenario, sol: Solution, runs: Sequence[Trajectory]
) -> list[Figure]:
    """Each engine variant's headline run on the reference, readable at any duration.

    One row per variant (its headline run: tuned, the paper's law, the finest dt; see
    `compare.engine_runs.headline`): the whole run, a zoom of `ZOOM_PERIODS` natural
    periods on each side of the run's largest error, and |x - x_ref| / x_s over time from
    the first sample after t = 0 (at t = 0 both start from the same state). The reference
    is drawn in the zoom on top, dashed, so the engine's line stays visible beneath it,
    and in the whole run as a grey band beneath the engine's line.
    """
    ok = [r for r in runs if r.ok]
    picked = set(headline([EngineRun.of(r.run) for r in ok]))
    shown = [r for r in ok if EngineRun.of(r.run) in picked]
    s = spec.scenario
    fine = np.arange(0.0, spec.t_end, min(spec.dts[0], s.period_n / 200))
    ref = sol.sample(fine)
    rows = max(len(shown), 1)
    fig = MplFigure(layout="constrained", figsize=(12, 1.8 * rows + 0.5))
    for i, run in enumerate(shown):
        whole, zoom, err = (fig.add_subplot(rows, 3, 3 * i + k) for k in (1, 2, 3))
        exact = sol.sample(run.t)
        error = np.abs(run.x - exact.x) / s.x_s
        t_worst = run.t[int(np.argmax(error))]
        color = RUN_COLOURS[i % len(RUN_COLOURS)]
        title = (
            f"{run.run.variant} · {run.run.friction} · {run.run.profile} · {seconds(run.run.dt)}"
        )
        for ax in (whole, zoom):
            ax.plot(run.t / s.period_n, run.x / s.x_s, color=color, lw=1.4, label=run.run.variant)
        zoom.plot(ref.t / s.period_n, ref.x / s.x_s, label="reference (exact)", **REFERENCE_STYLE)
        whole.plot(ref.t / s.period_n, ref.x / s.x_s, label="reference (exact)",
                   **WHOLE_RUN_REFERENCE_STYLE)  # fmt: skip
        end = spec.t_end / s.period_n
        lo = max(t_worst / s.period_n - ZOOM_PERIODS, 0.0)
        hi = min(t_worst / s.period_n + ZOOM_PERIODS, end)
        zoom.set_xlim(lo, hi)
        _fit_y(zoom, [run.t, ref.t], [run.x / s.x_s, ref.x / s.x_s], s.period_n)
        if hi - lo < end:  # the zoom shows a part: shade it in the whole run
            whole.axvspan(lo, hi, color="0.85", zorder=0)
        after = run.t > 0
        err.semilogy(*_envelope(run.t[after] / s.period_n, error[after]), color=color, lw=0.8)
        positive = error[after][error[after] > 0]
        if positive.size:
            err.set_ylim(max(np.percentile(positive, 1), positive.max() * 1e-8), positive.max() * 2)
        whole.set(ylabel="x / x_s", title=title)
        zoom.set(title=f"zoom: largest error at t = {t_worst / s.period_n:.3g} T_n")
        err.set(
            ylabel="|x - x_ref| / x_s", title=f"error, upper envelope (max {error.max():.2g} x_s)"
        )
        if i == 0:
            for ax in (whole, zoom):
                ax.legend(fontsize=7, loc="upper right")
        if i == rows - 1:
            for ax in (whole, zoom, err):
                ax.set_xlabel("t / T_n (natural periods)")
    if not shown:
        fig.add_subplot().text(0.5, 0.5, "no successful engine run", ha="center")
    return [
        _render(fig, f"{spec.name}: each engine's headline run on the reference", spec.description)
    ]


def _envelope(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The largest ``y`` in each of `ENVELOPE_BINS` stretches of ``t``, at its own time:
    a run of many stick-slip cycles draws as a line, not a solid block, and no peak is
    lost."""
    if len(t) <= ENVELOPE_BINS:
        return t, y
    edges = np.linspace(0, len(t), ENVELOPE_BINS + 1).astype(int)
    peaks = np.array([a + int(np.argmax(y[a:b])) for a, b in itertools.pairwise(edges)])
    return t[peaks], y[peaks]


def _fit_y(ax: object, ts: Sequence[np.ndarray], ys: Sequence[np.ndarray], _unit: float) -> None:
    """Scale ``ax``'s y axis to the data inside its x limits."""
    lo, hi = ax.get_xlim()  # type: ignore[attr-defined]
    inside = [y[(t / _unit >= lo) & (t / _unit <= hi)] for t, y in zip(ts, ys, strict=True)]
    values = np.concatenate([v for v in inside if v.size] or [np.zeros(1)])
    pad = 0.05 * (values.max() - values.min()) or 0.05
    ax.set_ylim(values.min() - pad, values.max() + pad)  # type: ignore[attr-defined]


def error_vs_dt_figure(name: str, results: pd.DataFrame, tolerance: float) -> Figure | None:
    """`ERROR_METRIC` against dt, one line per engine's headline mode (log-log).

    The tuned profile solid, the default profile dashed, a user's settings profile dotted,
    each engine one colour; the
    tolerance as a horizontal line; the legend outside the axes. None when the scenario
    has no successful run of a headline mode.
    """
    rows = results[(results["scenario"] == name) & (results["status"] == "ok")]
    rows = rows[
        [
            REGISTRY[v].default_friction == f
            for v, f in zip(rows["variant"], rows["friction"], strict=True)
        ]
    ]
    rows = (
        rows[np.isfinite(rows[ERROR_METRIC].astype(float))]
        if ERROR_METRIC in rows
        else rows.iloc[:0]
    )
    if rows.empty:
        return None
    fig = MplFigure(layout="constrained", figsize=(9, 3.6))
    ax = fig.add_subplot()
    own = [p for p in dict.fromkeys(rows["profile"]) if p not in ("tuned", "default")]
    styles = [("tuned", "-"), ("default", "--"), *((p, ":") for p in own)]
    for i, variant in enumerate(dict.fromkeys(rows["variant"])):
        for profile, style in styles:
            grp = rows[(rows["variant"] == variant) & (rows["profile"] == profile)].sort_values(
                "dt"
            )
            if grp.empty:
                continue
            ax.loglog(
                grp["dt"],
                grp[ERROR_METRIC].astype(float).clip(lower=1e-16),
                marker="o",
                ls=style,
                color=f"C{i % 10}",
                label=f"{variant} · {grp['friction'].iloc[0]} · {profile}",
            )
    ax.axhline(tolerance, color="tab:red", lw=0.8, ls=":", label=f"tolerance {tolerance:g} x_s")
    ax.set(xlabel="engine step dt [s]", ylabel="max |x - x_ref| / x_s")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _render(
        fig,
        f"{name}: error vs dt",
        "Each engine's mode closest to the paper's law (native, else the switch emulation): "
        "tuned solid, default dashed, your settings files' profiles dotted. Below the "
        "dotted red line a run meets the tolerance.",
    )


def cost_accuracy_figure(table: pd.DataFrame, tolerance: float, title: str) -> Figure | None:
    """Compute cost against error, one marker per configuration x dt, Pareto front drawn.

    ``table`` is a `compare.suite.decision.Ranking` table (median error and median cost
    over the same runs for every row). Colour: engine variant; marker: friction mode;
    filled: tuned, hollow: default profile, light: a settings file's. The front joins the
    points no other point beats in both error and cost, each labelled with its dt.
    """
    data = table.dropna(subset=["median_error", "median_cost"])
    if data.empty:
        return None
    fig = MplFigure(layout="constrained", figsize=(7.5, 3.8))
    ax = fig.add_subplot()
    variants = list(dict.fromkeys(data["variant"]))
    for _, r in data.iterrows():
        color = f"C{variants.index(r['variant']) % 10}"
        fill = {"tuned": color, "default": "none"}.get(r["profile"], to_rgba(color, 0.3))
        ax.scatter(
            max(r["median_error"], 1e-16),
            r["median_cost"],
            s=38,
            marker=MODE_MARKERS.get(r["friction"], "D"),
            edgecolors=color,
            facecolors=fill,
            linewidths=1.2,
            zorder=3,
        )
    front = data[pareto_front(data["median_error"], data["median_cost"])].sort_values(
        "median_error"
    )
    ax.step(
        front["median_error"].clip(lower=1e-16),
        front["median_cost"],
        where="post",
        color="0.3",
        lw=1.0,
        zorder=2,
    )
    for _, r in front.iterrows():
        ax.annotate(
            f"{r['variant']} {seconds(r['dt'])}",
            (max(r["median_error"], 1e-16), r["median_cost"]),
            fontsize=6.5,
            xytext=(4, 3),
            textcoords="offset points",
        )
    ax.axvline(tolerance, color="tab:red", lw=0.8, ls=":")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="median max |x - x_ref| / x_s (left is better)",
        ylabel="compute s per simulated s (down is cheaper)",
    )
    handles = [
        Line2D([], [], ls="", marker="o", color=f"C{i % 10}", label=v)
        for i, v in enumerate(variants)
    ]
    handles += [
        Line2D([], [], ls="", marker=m, color="0.3", label=f"{mode}")
        for mode, m in MODE_MARKERS.items()
        if mode in set(data["friction"])
    ]
    handles += [
        Line2D([], [], ls="", marker="o", color="0.3", label="tuned (filled)"),
        Line2D(
            [], [], ls="", marker="o", color="0.3", markerfacecolor="none", label="default (hollow)"
        ),
        Line2D([], [], color="0.3", label="Pareto front"),
        Line2D([], [], color="tab:red", ls=":", label=f"tolerance {tolerance:g}"),
    ]
    if not set(data["profile"]) <= {"tuned", "default"}:
        light = to_rgba("0.3", 0.3)
        mine = Line2D([], [], ls="", marker="o", color="0.3", markerfacecolor=light,
                      label="your settings (light)")  # fmt: skip
        handles.insert(-2, mine)
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _render(fig, title, "One marker per configuration and dt, over the same runs.")
