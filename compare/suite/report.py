"""``report.html``: one self-contained page with the results and the figures.

Figures are drawn with matplotlib's Agg canvas (no display, no pyplot state) and inlined
as base64 PNGs, so the page can be mailed or archived alone. It holds the paper's Figs. 3,
4, 6, 7 and 8 reproduced from the exact reference and the closed forms of
`reference.maps`, each engine overlaid on the reference per scenario, error vs dt, an
engine ranking and the full results table.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.figure import Figure as MplFigure

from engines import REGISTRY
from reference import Scenario, Solution, Trajectory, solve
from reference.maps import REGION_NAMES, f0, g0, region

from ..files import atomic_write
from ..metrics import spectrum

if TYPE_CHECKING:
    from .suite_file import Suite, SuiteScenario

__all__ = [
    "ERROR_METRIC",
    "Figure",
    "engine_capabilities",
    "error_vs_dt_figure",
    "paper_figures",
    "ranking",
    "reference_figure",
    "scenario_figures",
    "write_report",
]

#: The metric that ranks engines and is drawn against dt: max |x - x_ref| / x_s.
ERROR_METRIC = "max_abs_err_xs"
#: The default pass bound on ``ERROR_METRIC``: 1 % of x_s.
DEFAULT_TOLERANCE = 1e-2
#: Columns shown in the report's main table and the console summary (when present).
KEY_COLUMNS = (
    "scenario",
    "variant",
    "friction",
    "profile",
    "dt",
    "status",
    ERROR_METRIC,
    "rms_err_xs",
    "timing_err_median_periods",
    "missed_events",
    "spurious_events",
    "creep_max_xs",
    "regime_run",
    "regime_ref",
    "wall_time",
)
#: Samples of the wiper reference for Figs. 6-8: 2^17 over one surface period (1.38 s), so
#: dt ~ 1e-5 s resolves the natural period (9.6 ms) a thousandfold.
PAPER_SAMPLES = 2**17


@dataclass(frozen=True)
class Figure:
    """A rendered figure: title, caption and the PNG as base64 text."""

    title: str
    caption: str
    png: str


def _render(fig: MplFigure, title: str, caption: str) -> Figure:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return Figure(title, caption, base64.b64encode(buf.getvalue()).decode("ascii"))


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
    ax.legend(fontsize=8)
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
    ax.legend(fontsize=8)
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
    ax.legend(fontsize=8)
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
    """Each engine variant overlaid on the reference (finest dt, tuned profile if run).

    Left: block position x / x_s against t / T_n; right: |x - x_ref| / x_s.
    One row per engine variant, one line per friction mode.
    """
    shown = [r for r in runs if r.ok and r.run.dt == spec.dts[0]]
    profiles = sorted(r.run.profile for r in shown)
    profile = "tuned" if "tuned" in profiles else next(iter(profiles), "")
    shown = [r for r in shown if r.run.profile == profile]
    variants = list(dict.fromkeys(r.run.variant for r in shown))
    s = spec.scenario
    fine = np.arange(0.0, spec.t_end, min(spec.dts[0], s.period_n / 200))
    ref = sol.sample(fine)
    rows = max(len(variants), 1)
    fig = MplFigure(layout="constrained", figsize=(12, 2.6 * rows + 0.6))
    for i, variant in enumerate(variants or ["(no successful run)"]):
        ax, err = fig.add_subplot(rows, 2, 2 * i + 1), fig.add_subplot(rows, 2, 2 * i + 2)
        ax.plot(ref.t / s.period_n, ref.x / s.x_s, "k", lw=2.2, alpha=0.5, label="reference")
        for run in (r for r in shown if r.run.variant == variant):
            exact = sol.sample(run.t)
            label = run.run.friction
            ax.plot(run.t / s.period_n, run.x / s.x_s, lw=0.8, label=label)
            err.semilogy(
                run.t / s.period_n, np.abs(run.x - exact.x) / s.x_s + 1e-16, lw=0.7, label=label
            )
        ax.set(ylabel="x / x_s", title=f"{variant} ({profile}, dt = {spec.dts[0]:g} s)")
        err.set(ylabel="|x - x_ref| / x_s", title="error against the reference")
        ax.legend(fontsize=7, loc="upper right")
        if i == rows - 1:
            ax.set_xlabel("t / T_n")
            err.set_xlabel("t / T_n")
    return [_render(fig, f"{spec.name}: engines on the reference", spec.description)]


def error_vs_dt_figure(name: str, results: pd.DataFrame) -> Figure | None:
    """``ERROR_METRIC`` against dt for each variant x mode of scenario ``name``, log-log.

    None when the scenario has no successful run with that metric.
    """
    if ERROR_METRIC not in results.columns:
        return None
    rows = results[(results["scenario"] == name) & (results["status"] == "ok")]
    rows = rows[np.isfinite(rows[ERROR_METRIC].astype(float))]
    if rows.empty:
        return None
    fig = MplFigure(layout="constrained", figsize=(11, 4))
    variants = sorted(rows["variant"].unique())
    colors = {v: f"C{i}" for i, v in enumerate(variants)}
    styles = dict(zip(sorted(rows["friction"].unique()), ("-", "--", ":", "-."), strict=False))
    for i, profile in enumerate(("tuned", "default")):
        ax = fig.add_subplot(1, 2, i + 1)
        of_profile = rows[rows["profile"] == profile]
        for (variant, friction), grp in of_profile.groupby(["variant", "friction"]):
            grp = grp.sort_values("dt")
            ax.loglog(
                grp["dt"],
                grp[ERROR_METRIC].astype(float) + 1e-16,
                marker="o",
                ls=styles.get(friction, "-"),
                color=colors[variant],
                label=f"{variant} {friction}",
            )
        ax.set(xlabel="dt [s]", ylabel=f"{ERROR_METRIC} [x_s]", title=f"profile {profile}")
        if ax.has_data():
            ax.legend(fontsize=7)
    return _render(
        fig,
        f"{name}: error vs dt",
        "Max position error against the reference for each engine (colour) and friction "
        "mode (line style), per settings profile.",
    )


def ranking(results: pd.DataFrame) -> pd.DataFrame:
    """Engines ranked by the median of ``ERROR_METRIC`` over their runs (best first).

    One row per variant x friction mode x profile: runs, failed runs, median and max error,
    total wall time. Failed runs count as infinite error in the median, so an engine
    cannot rank well by failing its hard cases.
    """
    if results.empty:
        return pd.DataFrame()
    err = results.get(ERROR_METRIC, pd.Series(np.nan, index=results.index)).astype(float)
    err = err.where(results["status"] == "ok", np.inf)
    frame = results.assign(_err=err, _failed=results["status"] != "ok")
    table = frame.groupby(["variant", "friction", "profile"], as_index=False).agg(
        runs=("status", "size"),
        failed=("_failed", "sum"),
        err_median=("_err", "median"),
        err_max=("_err", "max"),
        wall_time=("wall_time", "sum"),
    )
    return table.sort_values(
        ["err_median", "failed", "wall_time"], na_position="last", ignore_index=True
    )


def engine_capabilities(results: pd.DataFrame) -> pd.DataFrame:
    """What each engine variant of ``results`` can represent, from its `Capabilities`:
    engine package and version, native mu_s != mu_k, friction modes, normal force, and
    the notes on what it cannot model faithfully (or emulates)."""
    if results.empty:
        return pd.DataFrame()
    rows = []
    for variant in sorted(results["variant"].unique()):
        engine = REGISTRY[variant]
        caps = engine.capabilities
        rows.append(
            {
                "variant": variant,
                "engine": f"{engine.distribution} {engine.version}",
                "native mu_s != mu_k": "yes" if caps.native_static_kinetic else "no",
                "friction modes": ", ".join(caps.friction_modes),
                "normal force": "yes" if caps.normal_force else "no",
                "notes": caps.notes,
            }
        )
    return pd.DataFrame(rows)


# --- the page ------------------------------------------------------------------------------

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1300px; color: #222; }
table { border-collapse: collapse; font-size: 12px; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #f0f0f0; }
figure { margin: 1.5em 0; }
figcaption { font-size: 13px; color: #555; max-width: 900px; }
img { max-width: 100%; }
"""


def _figure_html(fig: Figure) -> str:
    return (
        f'<figure><img alt="{html.escape(fig.title)}" src="data:image/png;base64,{fig.png}">'
        f"<figcaption><b>{html.escape(fig.title)}.</b> {html.escape(fig.caption)}"
        "</figcaption></figure>"
    )


def _table_html(frame: pd.DataFrame) -> str:
    return frame.to_html(index=False, na_rep="", float_format=lambda v: f"{v:.4g}", border=0)


def write_report(
    path: str | Path,
    suite: Suite,
    results: pd.DataFrame,
    figures: dict[str, list[Figure]],
    *,
    tolerance: float | None = None,
) -> Path:
    """Write the self-contained HTML report and return its path.

    Parameters
    ----------
    path : str or Path
        The ``report.html`` to write (via a temporary file and an atomic rename).
    suite : Suite
        The suite that was run (names, descriptions, parameters).
    results : DataFrame
        The rows of ``results.parquet``.
    figures : dict
        Per-scenario figures from `scenario_figures`, by scenario name.
    tolerance : float, optional
        The error a run may have and pass (max |x - x_ref| / x_s); default
        `DEFAULT_TOLERANCE`.
    """
    path = Path(path)
    parts = [
        f"<h1>stickslip report: {html.escape(suite.name)}</h1>",
        f"<p>{html.escape(suite.description)} Suite file: <code>{html.escape(suite.source)}"
        f"</code>. {len(results)} engine runs.</p>",
        "<h2>Engine ranking</h2>",
        _table_html(ranking(results)),
        "<h2>Engines: what each can represent</h2>",
        _table_html(engine_capabilities(results)),
        "<h2>The paper's figures, from the exact reference</h2>",
        *(_figure_html(f) for f in paper_figures()),
        "<h2>Scenarios</h2>",
    ]
    for spec in suite.scenarios:
        s = spec.scenario
        parts.append(
            f"<h3>{html.escape(spec.name)}</h3><p>{html.escape(spec.description)} "
            f"alpha = {s.alpha:.4g}, Omega = {s.Omega:.4g}, eta = {s.eta:.4g}, region "
            f"{int(region(alpha=s.alpha, Omega=s.Omega, eta=s.eta))}, "
            f"{spec.periods:g} surface periods.</p>"
        )
        rows = results[results["scenario"] == spec.name] if len(results) else results
        parts.append(_table_html(rows[[c for c in KEY_COLUMNS if c in rows.columns]]))
        parts.extend(_figure_html(f) for f in figures.get(spec.name, []))
        dt_fig = error_vs_dt_figure(spec.name, results) if len(results) else None
        if dt_fig is not None:
            parts.append(_figure_html(dt_fig))
    parts += [
        "<h2>All results</h2>",
        "<details><summary>every column</summary>",
        _table_html(results),
        "</details>",
    ]
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>stickslip: {html.escape(suite.name)}</title><style>{STYLE}</style></head>"
        f"<body>{''.join(parts)}</body></html>"
    )
    return atomic_write(path, lambda tmp: tmp.write_text(page, encoding="utf-8"))
