"""What a tune leaves for a person: every trial, the front, the sensitivities, the best.

- ``trials.parquet``: every trial (number, profile, each setting, dt, status, message,
  error, cost, creep, wall time, steps, whether it is on the front);
- ``pareto.png``: error against cost, the front joined, the default and tuned trials and
  the chosen one marked, the tolerance drawn;
- ``sensitivity-NAME.png`` per setting and for dt, from ``sensitivity.parquet``: error
  and creep against the setting, every other setting at the chosen trial's;
- ``best.toml``: the chosen trial as a settings file (`compare.settings_file`): the least
  cost among the trials within the tolerance, else the least error; ``stickslip compare
  --settings best.toml`` on the same scenario reproduces its error;
- ``summary.json``: the chosen trial, the tuned profile at its dt, the front.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from ..files import atomic_write
from ..settings_file import format_settings
from .study import DT_PARAM, ScanRun, Trial, Tune

__all__ = ["Chosen", "choose", "front", "write_outputs"]

TRIALS_NAME = "trials.parquet"
SCAN_NAME = "sensitivity.parquet"
PARETO_NAME = "pareto.png"
BEST_NAME = "best.toml"
SUMMARY_NAME = "summary.json"


def front(trials: Sequence[Trial]) -> list[Trial]:
    """The trials no other beats in both error and cost (ties kept), cheapest first."""
    ok = sorted((t for t in trials if t.status == "ok"), key=lambda t: (t.cost, t.error))
    kept: list[Trial] = []
    for trial in ok:
        if not kept or trial.error < kept[-1].error:
            kept.append(trial)
    return kept


@dataclass(frozen=True)
class Chosen:
    """The trial ``best.toml`` holds: the least cost within ``tolerance`` (``met``), else
    the least error (``met`` False); and the tuned profile's error at its dt."""

    trial: Trial
    met: bool
    tolerance: float
    tuned_error: float

    @property
    def beats_tuned(self) -> bool:
        """The chosen settings' error is at most the tuned profile's at the same dt."""
        return self.trial.error <= self.tuned_error


def choose(trials: Sequence[Trial], tolerance: float) -> tuple[Trial, bool]:
    """The trial of `Chosen` and whether it meets ``tolerance``.

    Raises
    ------
    ValueError
        When no trial succeeded.
    """
    ok = [t for t in trials if t.status == "ok"]
    if not ok:
        raise ValueError("every trial failed: no settings to choose")
    within = [t for t in ok if t.error <= tolerance]
    if within:
        return min(within, key=lambda t: (t.cost, t.error)), True
    return min(ok, key=lambda t: (t.error, t.cost)), False


def write_outputs(
    tune: Tune,
    trials: Sequence[Trial],
    scans: Sequence[ScanRun],
    chosen: Chosen,
    out: Path,
) -> dict[str, Any]:
    """Write every file of the module docstring into ``out``; the summary's contents."""
    line = front(trials)
    on_front = {t.number for t in line}
    table = pd.DataFrame([{**t.row(), "on_front": t.number in on_front} for t in trials])
    atomic_write(out / TRIALS_NAME, lambda tmp: table.to_parquet(tmp, index=False))
    scan_table = pd.DataFrame([asdict(r) | {"value": str(r.value)} for r in scans])
    atomic_write(out / SCAN_NAME, lambda tmp: scan_table.to_parquet(tmp, index=False))
    _save(pareto_figure(tune, trials, chosen), out / PARETO_NAME)
    for name in (*tune.engine.settings_space, DT_PARAM):
        runs = [r for r in scans if r.name == name]
        _save(sensitivity_figure(tune, name, runs, chosen), out / f"sensitivity-{name}.png")
    best = chosen.trial
    comment = (
        f"stickslip tune {tune.variant}: trial {best.number} of {len(trials)}, "
        f"{tune.metric} {best.error:.4g} at {best.cost:.4g} s of wall time per simulated "
        f"second\n({'the least cost within' if chosen.met else 'the least error: none met'} "
        f"the tolerance {chosen.tolerance:g}; friction mode {tune.friction})"
    )
    defaults = tune.engine.settings_space.defaults()
    changed = {k: v for k, v in best.settings.items() if v != defaults[k]}
    text = format_settings({tune.variant: changed}, {tune.variant: best.dt}, comment=comment)
    atomic_write(out / BEST_NAME, lambda tmp: tmp.write_text(text))
    summary = {
        "variant": tune.variant,
        "friction": tune.friction,
        "metric": tune.metric,
        "trials": len(trials),
        "failed": sum(t.status != "ok" for t in trials),
        "tolerance": chosen.tolerance,
        "met": chosen.met,
        "best": best.row(),
        "tuned_error_at_best_dt": chosen.tuned_error,
        "best_beats_tuned": chosen.beats_tuned,
        "front": [t.row() for t in line],
    }
    atomic_write(
        out / SUMMARY_NAME,
        lambda tmp: tmp.write_text(json.dumps(summary, indent=1, default=_json_default)),
    )
    return summary


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {value!r}")


def _save(fig: Figure, path: Path) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def pareto_figure(tune: Tune, trials: Sequence[Trial], chosen: Chosen) -> Figure:
    """Error against cost of every successful trial, coloured by dt; the front joined;
    the default and tuned trials and the chosen one marked; the tolerance drawn."""
    fig = Figure(layout="constrained", figsize=(7.5, 5.2))
    ax = fig.add_subplot()
    ok = [t for t in trials if t.status == "ok"]
    failed = len(trials) - len(ok)
    points = ax.scatter(
        [max(t.cost, 1e-12) for t in ok],
        [max(t.error, 1e-16) for t in ok],
        c=np.log10([t.dt for t in ok]),
        cmap="viridis",
        s=22,
        zorder=2,
    )
    fig.colorbar(points, ax=ax, label="log10 dt [s]")
    line = front(trials)
    ax.step([t.cost for t in line], [t.error for t in line], where="post", color="k", lw=1,
            label="front (no trial is both cheaper and more accurate)", zorder=1)  # fmt: skip
    for profile, marker in (("default", "s"), ("tuned", "D")):
        mine = [t for t in ok if t.profile == profile]
        steps = ", ".join(f"{t.dt:.2g}" for t in sorted(mine, key=lambda t: t.dt))
        ax.scatter([t.cost for t in mine], [t.error for t in mine], marker=marker, s=80,
                   facecolors="none", edgecolors="tab:red", linewidths=1.5, zorder=3,
                   label=f"{profile} profile at dt {steps} s")  # fmt: skip
    best = chosen.trial
    ax.scatter(best.cost, best.error, marker="*", s=220, color="tab:orange", edgecolors="k",
               zorder=4, label=f"best.toml: trial {best.number}, dt {best.dt:.3g} s")  # fmt: skip
    ax.axhline(chosen.tolerance, color="tab:red", lw=0.8, ls=":",
               label=f"tolerance {chosen.tolerance:g}")  # fmt: skip
    ax.set(xscale="log", yscale="log", xlabel="cost: wall time per simulated second [s/s]",
           ylabel=_metric_label(tune.metric))  # fmt: skip
    ax.set_title(
        f"{tune.variant} · {tune.friction}: {len(ok)} trials"
        + (f" ({failed} failed, not drawn)" if failed else "")
        + f" on {describe_scenario(tune)}",
        fontsize=10,
    )
    ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: the minor labels collide
    fig.legend(fontsize=7, loc="outside lower center", ncols=2)
    return fig


def sensitivity_figure(tune: Tune, name: str, runs: Sequence[ScanRun], chosen: Chosen) -> Figure:
    """Error (top) and creep in sticks (bottom) against one setting (or dt), every other
    setting at the chosen trial's, whose value is marked. A creep of exactly 0 (the engine
    held the stick to the bit) is a hollow marker on the bottom axis; a failed run a red
    cross on the top one. Text settings are points per choice, numbers a line."""
    fig = Figure(layout="constrained", figsize=(6.4, 4.2))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    setting = tune.engine.settings_space.get(name)
    text_values = setting is not None and setting.kind in (bool, str)
    labels = [str(r.value) for r in runs]
    x = np.arange(len(runs)) if text_values else np.array([float(r.value) for r in runs])
    style = "o" if text_values else "o-"
    error = np.array([r.error for r in runs])
    creep = np.array([r.creep for r in runs])
    top.plot(x, error, style, color="C0")
    top.axhline(chosen.tolerance, color="tab:red", lw=0.8, ls=":", label="tolerance")
    bad = [i for i, r in enumerate(runs) if r.status != "ok"]
    if bad:
        floor = np.nanmin(error) if np.isfinite(error).any() else 1.0
        top.scatter(x[bad], [floor] * len(bad), marker="x", color="tab:red", s=60,
                    label="failed run", zorder=3)  # fmt: skip
    positive = creep > 0
    bottom.plot(x[positive], creep[positive], style, color="C1")
    zero = creep == 0
    if zero.any():
        low = np.nanmin(creep[positive]) / 10 if positive.any() else 1e-16
        bottom.scatter(x[zero], [low] * int(zero.sum()), facecolors="none", edgecolors="C1",
                       label="0: no creep", zorder=3)  # fmt: skip
        bottom.legend(fontsize=7, loc="best")
    best = chosen.trial
    here = best.dt if setting is None else best.settings[name]
    marked = labels.index(str(here)) if text_values else float(here)
    shown = f"{here:.3g}" if isinstance(here, float) else str(here)
    for ax in (top, bottom):
        ax.axvline(marked, color="tab:orange", lw=1.2)
        ax.set_yscale("log")
    top.plot([], [], color="tab:orange", label=f"best.toml: {shown}")
    top.legend(fontsize=7, loc="best")
    if text_values:
        bottom.set_xticks(x, labels)
        bottom.set_xlim(-0.5, len(runs) - 0.5)
    elif setting is None or setting.log:
        bottom.set_xscale("log")
    unit = " [s]" if setting is None else (f" [{setting.unit}]" if setting.unit else "")
    top.set(ylabel=_metric_label(tune.metric))
    bottom.set(xlabel=f"{name}{unit}", ylabel="creep [x_s]")
    top.set_title(f"{tune.variant}: {name}, every other setting at best.toml's", fontsize=10)
    return fig


def describe_scenario(tune: Tune) -> str:
    """The tune's scenario in a few words: the paper's groups and the block, in SI."""
    s = tune.scenario.scenario
    return (f"alpha {s.alpha:.3g}, Omega {s.Omega:.3g}, eta {s.eta:.3g} (m {s.mass:.3g} kg, "
            f"k {s.stiffness:.3g} N/m), {tune.scenario.periods:g} periods")  # fmt: skip


def _metric_label(metric: str) -> str:
    return {"max_abs_err_xs": "max |x - x_ref| / x_s"}.get(metric, metric)
