"""Figures of a regime atlas: the simulated regimes under the paper's Fig. 4 curves.

Drawn with matplotlib's Agg canvas (no display, no pyplot state) and written as PNG files.
Both figures draw f0 (eq. 9: steady sticking possible below it) and g0 (eq. 22: the
symmetric sliding cycle possible above it) over the grid's cells; the regime map adds the
exact partition's boundary (`reference.partition`: where the symmetric cycle is a
possible motion, certified) and marks the cells that contradict the paper or the exact
partition (`compare.atlas.analysis.cell_verdicts`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from numpy.typing import NDArray

from reference.maps import f0, g0

from ..files import atomic_write
from .cells import SETTLED, Axis

__all__ = ["OUTCOMES", "Frame", "agreement_figure", "regime_figure"]

#: What a cell's initial states settled into (`cell_verdicts`' ``reached``), and colours.
OUTCOMES: dict[str, str] = {
    "stick": "#4c72b0",
    "slide": "#dd8452",
    "stick-slip": "#55a868",
    "stick+slide": "#8172b3",
    "stick+stick-slip": "#64b5cd",
    "slide+stick-slip": "#ccb974",
    "stick+slide+stick-slip": "#da8bc3",
    "": "#d9d9d9",
}
OUTCOME_LABELS = {"": "none settled"}
#: An engine's cell where none of its states settled within the horizon.
UNSETTLED_COLOUR = "#c6dbef"
#: An engine's cell where its states settled but the reference's did not: nothing to judge
#: them by (e.g. a stick-slip whose stick creeps by ~1e-4 x_s a period, repeating within
#: the engine tolerance long before it does within the reference's).
UNJUDGED_COLOUR = "#bcbddc"


def _edges(axis: Axis) -> NDArray[np.float64]:
    """Cell edges around the axis values (midpoints; geometric ones on a log axis)."""
    v = axis.values()
    if len(v) == 1:
        return np.array([v[0] * 0.95, v[0] * 1.05])
    mid = np.sqrt(v[1:] * v[:-1]) if axis.log else 0.5 * (v[1:] + v[:-1])
    first = v[0] ** 2 / mid[0] if axis.log else 2 * v[0] - mid[0]
    last = v[-1] ** 2 / mid[-1] if axis.log else 2 * v[-1] - mid[-1]
    return np.concatenate([[first], mid, [last]])


def _grid(cells: pd.DataFrame, column: str, omega: Axis, alpha: Axis) -> NDArray[np.float64]:
    """``column`` of the cells as an (alpha, Omega) image; NaN where a cell is missing."""
    image = np.full((alpha.count, omega.count), np.nan)
    image[cells["i_alpha"].to_numpy(), cells["i_omega"].to_numpy()] = cells[column].to_numpy()
    return image


@dataclass(frozen=True)
class Frame:
    """What a figure is drawn against: (Omega, alpha), or with ``scaled`` (1/Omega,
    alpha/eta) -- the frame in which a never-sticking motion does not depend on eta
    (the scaling law, `reference.orbits`) and the 6-reversal slides sit next to odd 1/Omega."""

    eta: float
    scaled: bool = False

    def x(self, omega: NDArray[np.float64]) -> NDArray[np.float64]:
        """Horizontal coordinate of ``omega``."""
        return 1.0 / omega if self.scaled else omega

    def y(self, alpha: NDArray[np.float64]) -> NDArray[np.float64]:
        """Vertical coordinate of ``alpha``."""
        return alpha / self.eta if self.scaled else alpha


def _curves(ax: Axes, frame: Frame, omega: Axis, alpha: Axis) -> None:
    om = np.linspace(omega.start, omega.stop, 2000)
    x, y = frame.x, frame.y
    with np.errstate(divide="ignore", invalid="ignore"):
        ax.plot(x(om), y(f0(om)), "k-", lw=1.4, label="f0 (eq. 9)")
        g = y(g0(Omega=om, eta=frame.eta))
        ax.plot(x(om), g, "w-", lw=1.4)  # a white halo: readable on every colour
        ax.plot(x(om), g, "k:", lw=1.2, label="g0 (eq. 22)")
    ax.set_xlim(*sorted(x(np.array([omega.start, omega.stop]))))
    ax.set_ylim(*y(np.array([alpha.start, alpha.stop])))
    ax.set_xscale("log" if omega.log else "linear")
    ax.set_yscale("log" if alpha.log else "linear")
    if frame.scaled:
        ax.set_xlabel("1 / Omega = omega / omega_b")
        ax.set_ylabel(f"alpha / eta = A / (x_s eta), eta = {frame.eta:g}")
    else:
        ax.set_xlabel("Omega = omega_b / omega")
        ax.set_ylabel("alpha = A / x_s")


def _outline(
    ax: Axes,
    cells: pd.DataFrame,
    column: str,
    frame: Frame,
    omega: Axis,
    alpha: Axis,
    colour: str,
    hatch: str,
    label: str,
) -> None:
    """Hatch the cells where the boolean ``column`` holds (isolated cells as markers)."""
    mask = cells[column].astype(bool)
    if not mask.any():
        return
    if omega.count < 2 or alpha.count < 2:
        ax.plot(frame.x(cells.loc[mask, "Omega"].to_numpy()),
                frame.y(cells.loc[mask, "alpha"].to_numpy()), colour + "x", ms=5,
                label=label)  # fmt: skip
        return
    image = _grid(cells.assign(_m=mask.astype(float)), "_m", omega, alpha)
    with rc_context({"hatch.color": colour, "hatch.linewidth": 0.6}):
        ax.contourf(frame.x(omega.values()), frame.y(alpha.values()), image,
                    levels=[0.5, 1.5], colors="none", hatches=[hatch])  # fmt: skip
    ax.fill([], [], facecolor="none", edgecolor=colour, hatch=hatch, lw=0, label=label)


def _exact_boundary(ax: Axes, cells: pd.DataFrame, frame: Frame, omega: Axis, alpha: Axis) -> None:
    """The edge of the cells where the symmetric cycle is a possible motion (certified)."""
    image = _grid(cells.assign(_c=cells["cycle_possible"].astype(float)), "_c", omega, alpha)
    if omega.count < 2 or alpha.count < 2 or not (0 < np.nansum(image) < image.size):
        return
    ax.contour(frame.x(omega.values()), frame.y(alpha.values()), image, levels=[0.5],
               colors="#c0392b", linewidths=1.6, linestyles="--", zorder=5)  # fmt: skip
    ax.plot([], [], "--", color="#c0392b", lw=1.6,
            label="exact: edge of the symmetric cycle as a possible motion")  # fmt: skip


def regime_figure(
    cells: pd.DataFrame, frame: Frame, omega: Axis, alpha: Axis, title: str, path: Path
) -> Path:
    """Each cell coloured by the regimes its initial states settled into, the cells that
    contradict the paper crossed out (and any that contradicts the exact partition
    ringed), those with a slide of more than 2 reversals a period hatched, f0, g0 and
    the exact boundary of the symmetric cycle as a possible motion drawn over it, in
    ``frame``; written to ``path``."""
    names = list(OUTCOMES)
    codes = cells.assign(_code=cells["reached"].map({n: k for k, n in enumerate(names)}))
    image = _grid(codes, "_code", omega, alpha)
    fig = Figure(layout="constrained", figsize=(9.5, 5.6))
    ax = fig.add_subplot()
    cmap = ListedColormap(list(OUTCOMES.values()))
    norm = BoundaryNorm(np.arange(len(names) + 1) - 0.5, len(names))
    ax.pcolormesh(frame.x(_edges(omega)), frame.y(_edges(alpha)), image, cmap=cmap, norm=norm)
    _outline(ax, cells, "contradicts_paper", frame, omega, alpha, "k", "xxxx",
             "contradicts the paper")  # fmt: skip
    _outline(ax, cells, "contradicts_exact", frame, omega, alpha, "r", "oo",
             "contradicts the exact partition")  # fmt: skip
    _outline(ax, cells, "multi_reversal_slide", frame, omega, alpha, "#1f3b73", "////",
             "slide with > 2 reversals a period")  # fmt: skip
    _exact_boundary(ax, cells, frame, omega, alpha)
    _curves(ax, frame, omega, alpha)
    present = [n for n in names if (cells["reached"] == n).any()]
    handles = [Patch(color=OUTCOMES[n], label=OUTCOME_LABELS.get(n, n)) for n in present]
    lines, labels = ax.get_legend_handles_labels()
    ax.legend(handles=handles + lines, labels=[h.get_label() for h in handles] + labels,
              fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # fmt: skip
    ax.set_title(title, fontsize=9)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def agreement_figure(
    agreement: pd.DataFrame, frame: Frame, omega: Axis, alpha: Axis, path: Path
) -> Path:
    """One panel per engine source: each cell coloured by the share of the initial states
    both the engine and the reference settled where the engine's regime is the
    reference's (red: a wrong regime); cells where the engine settled none within the
    horizon in pale blue (a slow approach, not a wrong regime: the reference shoots its
    orbits, an engine only follows its sections), where the reference settled none of
    those the engine did in pale purple (nothing to judge them by), grey where a run
    failed; f0 and g0 drawn over it, in ``frame``."""
    sources = sorted(agreement["source"].unique())
    settled = agreement["regime"].isin(SETTLED)
    per_cell = (
        agreement.assign(
            _failed=agreement["regime"] == "failed",
            _settled=settled,
            _agrees=agreement["agrees"].where(agreement["both_settled"]),
        )
        .groupby(["source", "i_omega", "i_alpha"], observed=True)
        .agg(share=("_agrees", "mean"), failed=("_failed", "any"), any_settled=("_settled", "any"))
        .reset_index()
    )
    per_cell["unsettled"] = (~per_cell["any_settled"] & ~per_cell["failed"]).astype(float)
    unjudged = per_cell["any_settled"] & per_cell["share"].isna() & ~per_cell["failed"]
    per_cell["unjudged"] = unjudged.astype(float)
    per_cell.loc[per_cell["failed"], "share"] = np.nan
    cols = min(len(sources), 3)
    rows = -(-len(sources) // cols)
    fig = Figure(layout="constrained", figsize=(4.6 * cols, 3.8 * rows))
    cmap = ListedColormap(["#c44e52", "#e5ae38", "#f2e35c", "#8fd175", "#2ca02c"]).with_extremes(
        bad="#7f7f7f"
    )
    overlays = {"unsettled": (UNSETTLED_COLOUR, "no state settled"),
                "unjudged": (UNJUDGED_COLOUR, "reference not settled")}  # fmt: skip
    mesh = None
    for k, source in enumerate(sources):
        ax = fig.add_subplot(rows, cols, k + 1)
        one = per_cell[per_cell["source"] == source]
        image = _grid(one, "share", omega, alpha)
        x, y = frame.x(_edges(omega)), frame.y(_edges(alpha))
        mesh = ax.pcolormesh(x, y, image, cmap=cmap, vmin=0, vmax=1)
        for column, (colour, _) in overlays.items():
            marked = np.ma.masked_not_equal(_grid(one, column, omega, alpha), 1.0)
            ax.pcolormesh(x, y, marked, cmap=ListedColormap([colour]), vmin=0, vmax=1)
        _curves(ax, frame, omega, alpha)
        mine = agreement[agreement["source"] == source]
        judged_here = mine.loc[mine["both_settled"], "agrees"]
        agree = 100 * judged_here.mean() if len(judged_here) else float("nan")
        waiting = 100 * (mine["regime"] == "not settled").mean()
        ax.set_title(f"{source}\n{agree:.1f} % of the states both settled agree; "
                     f"{waiting:.1f} % not settled", fontsize=8)  # fmt: skip
        if k == 0:
            lines, labels = ax.get_legend_handles_labels()
            patches = [Patch(color=colour, label=label) for colour, label in overlays.values()]
            names = [*labels, *(patch.get_label() for patch in patches)]
            ax.legend(handles=[*lines, *patches], labels=names, fontsize=6, loc="upper right")
    if mesh is not None:
        fig.colorbar(mesh, ax=fig.axes, label="states both settled: in the reference's regime")
    fig.suptitle(f"Engine regimes against the exact reference, eta = {frame.eta:g}", fontsize=10)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))
