"""``report.html``: one self-contained page that answers "which engine and settings can I
trust for this problem, and at what cost?".

The first screen decides: per scenario and engine variant, the cheapest run of the
engine's own mode closest to the paper's law that meets the tolerance, with a chip per dt
(its best run there, coloured pass or fail), beside compute cost against accuracy with
the Pareto front. Below: where tied errors come from, fair rankings (`decision.rankings`),
what each engine can represent, every scenario with its physical values, runs, overlays
and error vs dt, and the paper's figures from the exact reference. Tables sort on a click
(a few lines of inline script: the page works offline, mailed or archived alone); figures
are inlined PNGs (`figures`).
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from engines import REGISTRY
from reference import Event, solve
from reference.maps import REGION_NAMES, region

from ..classic_law import classic_law_stops
from ..engine_runs import seconds
from ..files import atomic_write
from . import decision
from .decision import DEFAULT_TOLERANCE, ERROR_METRIC
from .figures import Figure, cost_accuracy_figure, error_vs_dt_figure, paper_figures

if TYPE_CHECKING:
    from .suite_file import Suite, SuiteScenario

__all__ = ["DEFAULT_TOLERANCE", "ERROR_METRIC", "engine_capabilities", "write_report"]


def engine_capabilities(results: pd.DataFrame) -> pd.DataFrame:
    """What each engine variant of ``results`` can represent, from its `Capabilities`:
    engine package and version, native mu_s != mu_k, friction modes, normal force, and
    the notes on what it cannot model faithfully (or emulates)."""
    rows = []
    for variant in dict.fromkeys(results["variant"]) if len(results) else ():
        engine = REGISTRY[variant]
        caps = engine.capabilities
        rows.append(
            {
                "variant": variant,
                "engine": f"{engine.distribution} {engine.version}",
                "native": "yes" if caps.native_static_kinetic else "no",
                "modes": ", ".join(caps.friction_modes),
                "normal": "yes" if caps.normal_force else "no",
                "notes": caps.notes,
            }
        )
    return pd.DataFrame(rows)


# --- tables --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Column:
    """A table column: its header in words with the unit, the frame's key, and how to show
    a value (numbers right-aligned and sorted by value, text left)."""

    header: str
    key: str
    show: Callable[[Any], str] | None = None  # None: text

    @property
    def numeric(self) -> bool:
        """Whether the column holds numbers."""
        return self.show is not None


def _sci(value: Any) -> str:
    return "" if _missing(value) else f"{float(value):.2g}"


def _count(value: Any) -> str:
    return "" if _missing(value) else f"{int(value)}"


def _dt(value: Any) -> str:
    return "" if _missing(value) else seconds(float(value)).removesuffix(" s")


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _table(frame: pd.DataFrame, columns: Sequence[Column], *, css: str = "") -> str:
    """A sortable HTML table of ``frame``'s ``columns`` (click a header to sort); a number
    cell carries its sort key (``data-v``), which also right-aligns it (`STYLE`)."""
    head = "".join(
        f'<th class="{"num" if c.numeric else "text"}">{html.escape(c.header)}</th>'
        for c in columns
    )
    body = []
    for row in frame.to_dict("records"):
        cells = []
        for c in columns:
            value = row.get(c.key)
            if c.show is None:
                cells.append(f"<td>{html.escape('' if _missing(value) else str(value))}</td>")
            else:  # the sort key to 7 digits: the page shows 2 to 4 (and stays small)
                sort = "NaN" if _missing(value) else f"{float(value):.7g}"
                cells.append(f'<td data-v="{sort}">{c.show(value)}</td>')
        body.append(f"<tr>{''.join(cells)}</tr>")
    return (
        f'<table class="sortable {css}"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


RANKING_COLUMNS = (
    Column("rank", "rank", _count),
    Column("engine variant", "variant"),
    Column("friction", "friction"),
    Column("profile", "profile"),
    Column("dt [s]", "dt", _dt),
    Column("runs", "runs", _count),
    Column("passed", "passed", _count),
    Column("failed", "failed", _count),
    Column("median max error [x_s]", "median_error", _sci),
    Column("worst max error [x_s]", "worst_error", _sci),
    Column("missed + spurious events", "wrong_events", _count),
    Column("median compute [s per simulated s]", "median_cost", _sci),
)
BEST_COLUMNS = (
    Column("scenario", "scenario"),
    Column("engine variant", "variant"),
    Column("dt [s]", "dt", _dt),
    Column("friction", "friction"),
    Column("profile", "profile"),
    Column("max |x − x_ref| [x_s]", "error", _sci),
    Column("missed events", "missed_events", _count),
    Column("spurious events", "spurious_events", _count),
    Column("creep in stick, max [x_s]", "creep_max_xs", _sci),
    Column("steps per s", "steps_per_s", _sci),
    Column("compute [s per simulated s]", "cost", _sci),
    Column("verdict", "verdict"),
)
RUN_COLUMNS = (
    Column("engine variant", "variant"),
    Column("friction", "friction"),
    Column("profile", "profile"),
    Column("dt [s]", "dt", _dt),
    Column("max |x − x_ref| [x_s]", "error", _sci),
    Column("RMS error [x_s]", "rms_err_xs", _sci),
    Column("event timing error, median [T_n]", "timing_err_median_periods", _sci),
    Column("missed events", "missed_events", _count),
    Column("spurious events", "spurious_events", _count),
    Column("creep in stick, max [x_s]", "creep_max_xs", _sci),
    Column("long-term regime: engine", "regime_run"),
    Column("exact", "regime_ref"),
    Column("compute [s per simulated s]", "cost", _sci),
    Column("verdict", "verdict"),
)
CAPABILITY_COLUMNS = (
    Column("engine variant", "variant"),
    Column("package", "engine"),
    Column("own μ_s ≠ μ_k", "native"),
    Column("friction modes", "modes"),
    Column("normal force", "normal"),
    Column("what it cannot model faithfully, or emulates", "notes"),
)


# --- the first screen ----------------------------------------------------------------------


def _verdict(row: dict[str, Any]) -> str:
    return "pass" if row["passed"] else row["reason"] or "fail"


def _chip(row: dict[str, Any] | None, dt: float) -> str:
    label = _dt(dt)
    if row is None:
        return f'<span class="chip none" title="not run at dt = {seconds(dt)}">{label}</span>'
    tip = f"dt = {seconds(dt)}: {row['friction']} · {row['profile']}, " + (
        f"error {row['error']:.2g} x_s, {_count(row.get('missed_events'))} missed / "
        f"{_count(row.get('spurious_events'))} spurious events, creep "
        f"{_sci(row.get('creep_max_xs'))} x_s, {_sci(row['steps_per_s'])} steps/s"
        if row["status"] == "ok"
        else row["reason"]
    )
    css = "pass" if row["passed"] else "fail"
    return f'<span class="chip {css}" title="{html.escape(tip)}">{label}</span>'


def _cell(best: dict[str, Any] | None, per_dt: pd.DataFrame, dts: Sequence[float]) -> str:
    if best is None:
        return '<td class="cell none">not run</td>'
    by_dt = {float(r["dt"]): r for r in per_dt.to_dict("records")}
    chips = "".join(_chip(by_dt.get(dt), dt) for dt in dts)
    if best["passed"]:
        head = (
            f"<b>✓ {_dt(best['dt'])} s</b> · {best['profile']}<br>"
            f"{best['error']:.2g} x_s · {best['cost']:.2g} s/s"
        )
    else:
        what = f"{best['error']:.2g} x_s" if best["status"] == "ok" else "failed"
        head = f"<b>✗</b> best {what}<br>{_dt(best['dt'])} s · {best['profile']}"
    css = "pass" if best["passed"] else "fail"
    return f'<td class="cell {css}">{head}<div class="chips">{chips}</div></td>'


def _decision_matrix(
    judged: pd.DataFrame, suite: Suite, classic_stops: dict[str, list[Event]]
) -> str:
    """Scenario x engine variant: the cheapest passing run of the engine's paper-law mode,
    with one chip per dt for the best run there."""
    law = judged[judged["paper_law"]]
    cheapest = {
        (r["scenario"], r["variant"]): r for r in decision.cheapest_passing(law).to_dict("records")
    }
    best = decision.best_at_each_dt(law)
    variants = list(dict.fromkeys(judged["variant"]))
    modes = {v: REGISTRY[v].default_friction for v in variants}
    head = "".join(
        f"<th>{html.escape(v)}<br><small>{html.escape(modes[v])}</small></th>" for v in variants
    )
    rows = []
    for spec in suite.scenarios:
        s = spec.scenario
        code = int(region(alpha=s.alpha, Omega=s.Omega, eta=s.eta))
        cells = "".join(
            _cell(
                cheapest.get((spec.name, v)),
                best[(best["scenario"] == spec.name) & (best["variant"] == v)],
                spec.dts,
            )
            for v in variants
        )
        stops = len(classic_stops[spec.name])
        flag = (
            f'<br><small class="law" title="{stops} reversals of the exact solution need a '
            "force to stick between F_k and F_s: the classic Coulomb law (Drake's) sticks "
            f'there, the paper&#x27;s law reverses">⚑ {stops} classic-law stops</small>'
            if stops
            else ""
        )
        rows.append(
            f'<tr><th class="scenario"><a href="#scenario-{html.escape(spec.name)}">'
            f"{html.escape(spec.name)}</a><br><small>region {code} · α {s.alpha:.3g} · "
            f"Ω {s.Omega:.3g} · η {s.eta:.3g}</small>{flag}</th>{cells}</tr>"
        )
    return (
        f'<table class="matrix"><thead><tr><th>scenario</th>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def _passing_summary(passing: int, scenarios: int) -> str:
    """``3 of 8 scenarios have an engine that passes ...``, or the one scenario's verdict."""
    if scenarios == 1:
        verdict = "an engine passes" if passing else "no engine passes"
        return f"In this scenario {verdict} with the paper's law."
    return f"{passing} of {scenarios} scenarios have an engine that passes with the paper's law."


def _first_screen(
    judged: pd.DataFrame,
    suite: Suite,
    tolerance: float,
    main: decision.Ranking,
    classic_stops: dict[str, list[Event]],
) -> str:
    x_s = {spec.scenario.x_s for spec in suite.scenarios}
    stretch = f" ({1e3 * x_s.pop():.3g} mm here)" if len(x_s) == 1 else ""
    passing = judged[judged["paper_law"] & judged["passed"]]
    explain = (
        f"A run <b>passes</b> when it completes and its largest position error max |x − x_ref| "
        f"stays within <b>{tolerance:g} x_s</b>, x_s = μ_s N / k being the spring's stretch at "
        f"breakaway{stretch} (set with <code>--tolerance</code>; default {DEFAULT_TOLERANCE:g}). "
        "Each cell: the cheapest passing run of the engine's own mode closest to the paper's "
        "law (under its name: native μ_s ≠ μ_k, else the switch emulation; drake-discrete has "
        "only one coefficient) — its dt, profile, error and compute seconds per simulated "
        "second — and one chip per dt, green where its best run there passes (hover for the "
        "numbers: error, events, creep, steps/s)."
    )
    chart = cost_accuracy_figure(main.table, tolerance, "Compute cost against accuracy")
    ties = decision.ties(main)
    why = (
        "<b>Where tied errors come from</b> (finest dt; "
        + html.escape(main.label)
        + ")<ul>"
        + "".join(f"<li>{html.escape(t)}</li>" for t in ties)
        + "</ul>"
        if ties
        else ""
    )
    return (
        f'<section id="decision"><p class="lead">{len(judged)} engine runs; '
        f"{_passing_summary(passing['scenario'].nunique(), len(suite.scenarios))} {explain}</p>"
        f"{_decision_matrix(judged, suite, classic_stops)}"
        f'<div class="first"><div class="chart">{_figure_html(chart) if chart else ""}</div>'
        f'<div class="ties">{why}</div></div></section>'
    )


# --- the sections below --------------------------------------------------------------------


def _ranking_html(ranking: decision.Ranking, tolerance: float, *, first: bool) -> str:
    """A ranking's tables, one per dt (the finest open); the first ranking's chart and ties
    are on the first screen, a further one's here."""
    parts = [f"<h3>{html.escape(ranking.label)}</h3>"]
    ties = [] if first else decision.ties(ranking)
    chart = (
        None if first else cost_accuracy_figure(ranking.table, tolerance, "Cost against accuracy")
    )
    if chart is not None:
        parts.append(_figure_html(chart))
    if ties:
        parts.append(
            '<div class="ties"><b>Where tied errors come from.</b><ul>'
            + "".join(f"<li>{html.escape(t)}</li>" for t in ties)
            + "</ul></div>"
        )
    for i, (dt, rows) in enumerate(ranking.table.groupby("dt", sort=True)):
        parts.append(
            f"<details{' open' if i == 0 else ''}><summary>dt = {seconds(float(dt))}: "
            f"{len(rows)} configurations</summary>{_table(rows, RANKING_COLUMNS, css='ranking')}"
            "</details>"
        )
    return "".join(parts)


def _si_values(spec: SuiteScenario) -> str:
    s = spec.scenario
    code = int(region(alpha=s.alpha, Omega=s.Omega, eta=s.eta))
    return (
        f"m = {1e3 * s.mass:.4g} g, k = {s.stiffness:.4g} N/m, μ_s = {s.mu_s:.4g}, "
        f"μ_k = {s.mu_k:.4g}, P = {s.load:.4g} N, N = {s.normal_force:.4g} N, "
        f"A = {1e3 * s.amplitude:.4g} mm, plate {s.omega_b / (2 * math.pi):.4g} Hz, "
        f"x_s = {1e3 * s.x_s:.4g} mm, natural period T_n = {1e3 * s.period_n:.4g} ms — "
        f"α = {s.alpha:.4g}, Ω = {s.Omega:.4g}, η = {s.eta:.4g}, region {code} "
        f"({REGION_NAMES[code]}); {spec.periods:g} plate periods = {spec.t_end:.4g} s"
    )


def _classic_law_note(spec: SuiteScenario, stops: Sequence[Event]) -> str:
    """Where the classic Coulomb law would stick and the paper's reverses, in words."""
    if not stops:
        return ""
    s = spec.scenario
    times = ", ".join(f"{e.t / s.period_n:.3g}" for e in stops[:6])
    more = f" and {len(stops) - 6} more" if len(stops) > 6 else ""
    return (
        f'<p class="law">⚑ At {len(stops)} of the exact solution&#x27;s reversals (t / T_n = '
        f"{times}{more}) the force to stick lies between F_k and F_s: the paper's law "
        "(eq. 15) slides on, reversed; the classic Coulomb law, which grants μ_s at every stop "
        "(Drake's Stribeck friction, PhysX's static friction, or any velocity test), sticks. "
        "An engine with that law "
        "departs from the reference here by the two laws' difference, not by its accuracy "
        "(drake-continuous on the stick-slip case α 3, Ω 0.4: 0.156 x_s from the paper's "
        "law, 1.0e-3 x_s from the classic one).</p>"
    )


def _scenario_html(
    spec: SuiteScenario,
    judged: pd.DataFrame,
    figures: Sequence[Figure],
    tolerance: float,
    classic_stops: Sequence[Event],
) -> str:
    rows = judged[judged["scenario"] == spec.name]
    ordered = rows.assign(_broken=rows["status"] != "ok").sort_values(
        ["_broken", "error"], na_position="last", kind="stable"
    )
    ordered = ordered.assign(verdict=[_verdict(r) for r in ordered.to_dict("records")])
    parts = [
        f'<h3 id="scenario-{html.escape(spec.name)}">{html.escape(spec.name)}</h3>',
        f'<p>{html.escape(spec.description)}</p><p class="si">{html.escape(_si_values(spec))}</p>'
        + _classic_law_note(spec, classic_stops),
        f"<details><summary>{len(rows)} runs, best first (sortable)</summary>"
        f"{_table(ordered, RUN_COLUMNS, css='runs')}</details>",
        *(_figure_html(f) for f in figures),
    ]
    dt_fig = error_vs_dt_figure(spec.name, rows, tolerance)
    if dt_fig is not None:
        parts.append(_figure_html(dt_fig))
    return "".join(parts)


def _figure_html(fig: Figure) -> str:
    return (
        f'<figure><img alt="{html.escape(fig.title)}" src="data:image/png;base64,{fig.png}">'
        f"<figcaption><b>{html.escape(fig.title)}.</b> {html.escape(fig.caption)}"
        "</figcaption></figure>"
    )


STYLE = """
body { font-family: system-ui, sans-serif; margin: 1em auto; max-width: 1880px; padding: 0 1em;
       color: #222; }
h1 { font-size: 22px; margin: 0.2em 0; }
.lead { font-size: 13px; max-width: 1500px; margin: 0.3em 0 0.6em; }
.first { display: flex; gap: 1em; align-items: flex-start; }
.chart { flex: 0 0 auto; } .chart figure { margin: 0; } .chart img { width: 600px; }
.first .ties { flex: 1 1 400px; font-size: 12.5px; }
table { border-collapse: collapse; font-size: 12px; margin: 0.6em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; vertical-align: top; }
th { background: #f0f0f0; }
td[data-v], th.num { text-align: right; font-variant-numeric: tabular-nums; }
td, th.text { text-align: left; }
table.sortable th { cursor: pointer; user-select: none; }
table.sortable th[data-order="asc"]::after { content: " ▲"; }
table.sortable th[data-order="desc"]::after { content: " ▼"; }
table.runs { table-layout: fixed; width: 100%; } table.runs td { overflow-wrap: anywhere; }
table.matrix td.cell { min-width: 118px; font-size: 11.5px; line-height: 1.3; }
table.matrix th.scenario { text-align: left; white-space: nowrap; }
td.pass { background: #e3f4e1; } td.fail { background: #fbe3e0; } td.none { color: #999; }
.chips { margin-top: 2px; white-space: nowrap; }
.chip { display: inline-block; font-size: 10px; padding: 0 3px; margin-right: 2px;
        border-radius: 3px; color: #fff; }
.chip.pass { background: #2e7d32; } .chip.fail { background: #c62828; }
.chip.none { background: #bbb; }
.ties { font-size: 13px; background: #fff8e1; padding: 0.4em 0.8em; max-width: 1500px; }
.si { font-size: 13px; color: #333; }
.law { color: #8a4b00; } p.law { font-size: 13px; max-width: 1300px; }
details { margin: 0.4em 0; } summary { cursor: pointer; font-size: 13px; }
figure { margin: 1em 0; }
figcaption { font-size: 13px; color: #555; max-width: 1100px; }
img { max-width: 100%; }
"""

#: Click a header to sort its table by that column (numbers by value, text by text); again
#: to reverse. Empty numbers sort last.
SORT_SCRIPT = """
document.querySelectorAll("table.sortable").forEach(function (table) {
  table.querySelectorAll("thead th").forEach(function (th, col) {
    th.addEventListener("click", function () {
      var asc = th.dataset.order !== "asc";
      table.querySelectorAll("thead th").forEach(function (h) { delete h.dataset.order; });
      th.dataset.order = asc ? "asc" : "desc";
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      var key = function (row) {
        var cell = row.cells[col];
        return cell.dataset.v === undefined ? cell.textContent : parseFloat(cell.dataset.v);
      };
      rows.sort(function (a, b) {
        var x = key(a), y = key(b), c;
        if (typeof x === "number") {
          if (isNaN(x) || isNaN(y)) { return isNaN(x) - isNaN(y); }
          c = x - y;
        } else { c = x.localeCompare(y); }
        return asc ? c : -c;
      });
      rows.forEach(function (row) { body.appendChild(row); });
    });
  });
});
"""


def _classic_stops(spec: SuiteScenario) -> list[Event]:
    """Where the classic Coulomb law would stick instead (`classic_law_stops`); none for a
    scenario whose exact reference fails (the runner made its rows failed, saying why)."""
    try:
        sol = solve(spec.scenario, spec.t_end, x0=spec.x0_si, v0=spec.v0_si)
    except Exception:  # the same failure as the runner's: its rows carry the message
        return []
    return classic_law_stops(sol)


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
        Per-scenario figures from `figures.scenario_figures`, by scenario name.
    tolerance : float, optional
        The error a run may have and pass (max |x - x_ref| / x_s); default
        `DEFAULT_TOLERANCE`.
    """
    tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
    judged = decision.judge(results, tol)
    rankings = decision.rankings(judged)
    classic_stops = {spec.name: _classic_stops(spec) for spec in suite.scenarios}
    best = decision.best_at_each_dt(judged[judged["paper_law"]]) if len(judged) else judged
    best = best.assign(verdict=[_verdict(r) for r in best.to_dict("records")])
    parts = [
        f"<h1>stickslip · {html.escape(suite.name)}: which engine and settings meet the "
        "tolerance, at what cost</h1>",
        _first_screen(judged, suite, tol, rankings[0], classic_stops)
        if rankings
        else "<p>No engine runs.</p>",
        "<details><summary>The same in numbers: the best run of each scenario, engine and dt "
        "(sortable)</summary>",
        _table(best, BEST_COLUMNS),
        "</details>",
        '<h2>Rankings</h2><p class="lead">Each table ranks configurations (engine variant, '
        "friction mode, profile) at each dt apart, over runs every row of it shares: by runs "
        "passed, then failed runs, then the median of the max error. A failed run is "
        "counted, never given an error.</p>",
        *(_ranking_html(r, tol, first=i == 0) for i, r in enumerate(rankings)),
        "<h2>Engines: what each can represent</h2>",
        _table(engine_capabilities(results), CAPABILITY_COLUMNS),
        "<h2>Scenarios</h2>",
        f"<p>Suite file: <code>{html.escape(suite.source)}</code>. "
        f"{html.escape(suite.description)}</p>",
        *(
            _scenario_html(spec, judged, figures.get(spec.name, []), tol, classic_stops[spec.name])
            for spec in suite.scenarios
        ),
        "<h2>The paper's figures, from the exact reference</h2>",
        "<details><summary>Figs. 3, 4, 6, 7 and 8</summary>",
        *(_figure_html(f) for f in paper_figures()),
        "</details>",
        "<p>Every column of every run: <code>results.parquet</code> beside this page.</p>",
    ]
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>stickslip: {html.escape(suite.name)}</title><style>{STYLE}</style></head>"
        f"<body>{''.join(parts)}<script>{SORT_SCRIPT}</script></body></html>"
    )
    return atomic_write(Path(path), lambda tmp: tmp.write_text(page, encoding="utf-8"))
