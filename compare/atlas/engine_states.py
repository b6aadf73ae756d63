"""Engine states of the atlas: one initial state run by an engine and named by the
reference's Poincare classifier, stopping once it has settled -- or once it is out of
reach of settling within the horizon.

An engine state runs in chunks of surface periods (a resumable `engines.Run`, each chunk
continuing from the engine's own state: every period for the first `FIRST_LOOKS`, then
`CHUNK_PERIODS` at a time) and is looked at after each: it stops at the second look in a
row whose sections have settled on the same regime and period, or at a look from
`FIRST_SHOT` periods on where shooting on the engine's own map finds the sliding orbit
it closes in on (`engine_shot`), as the reference settles by shooting (`engine_state`).
A state whose sections are still far from repeating at every period multiple, and not
closing in fast enough to repeat within the horizon even at twice their recent rate
(`_out_of_reach`), stops "not settled" as its whole horizon would have ended. Otherwise
it runs the whole horizon. The states of a batch (`engines.Engine.batched`) are looked
at and stopped by the same rule (`engine_batch_states`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reference import Scenario, Trajectory
from reference.longterm import LongTerm, classify_sections

from ..engine_runs import EngineRun
from .engine_orbits import FIT_PAIRS, engine_sections, period_events, shoot_slide

__all__ = [
    "CHUNK_PERIODS",
    "ENGINE_TOL",
    "FIRST_LOOKS",
    "FIRST_SHOT",
    "REACH_MARGIN",
    "REACH_SPEEDUP",
    "REACH_WINDOW",
    "SHOT_SPACING",
    "engine_batch_states",
    "engine_long_term",
    "engine_shot",
    "engine_state",
    "look_periods",
]

#: Section tolerances for engine runs, in units of (1 + alpha): tuned engines at
#: dt = 1e-5 reproduce the stick-slip case to ~1e-3 x_s (tests/test_*_adapter.py), so
#: their sections cannot repeat more tightly than that; a repeat or a geometric tail
#: within it settles the regime's name, which is all the atlas compares.
ENGINE_TOL = 1e-3
#: Early stop: an engine state is looked at after each of its first `FIRST_LOOKS` surface
#: periods, as the exact solver checks its sections every period (most states that stick
#: settle within 2-4 periods, and a look at a short run costs little), then every
#: `CHUNK_PERIODS` periods: a look rebuilds the whole run so far, so looking every period
#: costs more than it saves (24 Omega x 6 alpha cells of the 24 x 24 atlas, pymunk and
#: mujoco-joint: 313 s with a look every period, 238 s with these, one after the other).
FIRST_LOOKS = 10
CHUNK_PERIODS = 5
#: The out-of-reach stop (`_out_of_reach`): a state not yet settled is projected from
#: its last `REACH_WINDOW` periods (the rate at which its sections' distances at each
#: period multiple shrank over them, a steady approach's multiplier; measured on pymunk
#: and mujoco-joint slides of the 24 x 24 atlas: 0.88-0.99 a period, slower as they
#: close in) ...
REACH_WINDOW = 10
#: ... at `REACH_SPEEDUP` times that rate in log (a margin for an approach that speeds
#: up; the measured ones slow down) ...
REACH_SPEEDUP = 2.0
#: ... and is out of reach when even so its distance at every period multiple stays
#: above `REACH_MARGIN` engine tolerances at the horizon: a repeat needs the distance
#: within one, a contraction with ratio r within (1 - r) / r of one, at most 10 for any
#: r >= 1/11 (a faster contraction projects far below the margin).
REACH_MARGIN = 10.0
#: Shooting (`engine_shot`): the first look that shoots, and the factor between the run
#: lengths of shooting looks (as the reference spaces its shots: each costs a few maps,
#: and a slide's transient takes a few periods to close in linearly).
FIRST_SHOT = 5
SHOT_SPACING = 1.5


def _may_have_settled(scenario: Scenario, sections: NDArray[np.float64], max_multiple: int) -> bool:
    """Whether the sections alone could have settled: the classifier of `engine_long_term`
    on them with no stick recorded. Its repeat and contraction tests read the sections
    only, and the stick counts can only veto a contraction (the regime must have stopped
    changing), so False means `engine_long_term` says "not settled" too -- and the run's
    segmentation, the costly part of a look, is skipped."""
    n = len(sections) - 1
    none = np.zeros(n)
    lt = classify_sections(
        scenario, sections, none, none.astype(np.int64), max_multiple=max_multiple,
        tol=ENGINE_TOL, tol_extrap=ENGINE_TOL,
    )  # fmt: skip
    return lt.regime != "not settled"


def _out_of_reach(
    scenario: Scenario, sections: NDArray[np.float64], periods: int, max_multiple: int
) -> bool:
    """Whether sections 0..n that have not settled cannot settle by the horizon
    ``periods``: at every period multiple p <= ``max_multiple`` the distance d_p =
    |s_n - s_(n-p)| shrank over the last `REACH_WINDOW` periods (a steady approach, not
    a regime changing), and projected to the horizon at `REACH_SPEEDUP` times that rate
    in log it stays above `REACH_MARGIN` engine tolerances -- the repeat and contraction
    tests of the classifier need it within one, or within (1 - r) / r of one. False
    before the window (n < `REACH_WINDOW` + max_multiple) and wherever some d_p did not
    shrink: such a state runs on."""
    n = len(sections) - 1
    if n < REACH_WINDOW + max_multiple or n >= periods:
        return False
    p = np.arange(1, max_multiple + 1)
    now = np.abs(sections[n] - sections[n - p]).sum(axis=1)
    then = np.abs(sections[n - REACH_WINDOW] - sections[n - REACH_WINDOW - p]).sum(axis=1)
    if not np.all(now < then):
        return False
    rate = (now / then) ** (REACH_SPEEDUP / REACH_WINDOW)  # per period
    at_horizon = now * rate ** (periods - n)
    return bool(np.all(at_horizon > REACH_MARGIN * ENGINE_TOL * (1.0 + scenario.alpha)))


def engine_long_term(traj: Trajectory, *, max_multiple: int = 8) -> LongTerm:
    """The long-term regime of an engine run, by the reference's Poincare classifier.

    Sections are the run's (x, v) at t = k T_b, interpolated linearly between samples
    (O(dt^2) for x); stick time, sticks begun and reversals per period are counted from
    the run's segmentation (`period_events`). Tolerances are `ENGINE_TOL`.
    """
    sections = engine_sections(traj)
    events = period_events(traj, len(sections) - 1)
    return classify_sections(
        traj.scenario, sections, events.stick_time, events.stick_starts,
        reversals=events.reversals, max_multiple=max_multiple, tol=ENGINE_TOL,
        tol_extrap=ENGINE_TOL,
    )  # fmt: skip


def engine_shot(run: EngineRun, traj: Trajectory, *, max_multiple: int = 8) -> LongTerm | None:
    """The sliding orbit an engine run has settled onto, by shooting on the engine's own
    map (`engine_orbits.shoot_slide`), or None.

    Decided as the reference decides a shot (`reference.longterm.long_term`): for a
    stride q of 1 and of the period multiple at which the last section comes back
    closest, where the last 2q periods slid throughout with the same reversals at stride
    q, an orbit of q periods is shot from the sections; the run has settled onto it when
    it is stable by its multipliers, slides with the reversals of the run's last q
    periods, and the last section is closer to it than the first of those the shot was
    fitted to, (`FIT_PAIRS` + 1) q periods before (or within `ENGINE_TOL`): a spiral onto
    the orbit comes closer over a turn, not at every period.
    """
    s = traj.scenario
    tol = ENGINE_TOL * (1.0 + s.alpha)
    sections = engine_sections(traj)
    n = len(sections) - 1
    events = period_events(traj, n)

    def slides_alike(q: int) -> bool:
        last = slice(n - 2 * q, n)
        turns = events.reversals
        return (
            n >= 2 * q
            and not events.stick_time[last].any()
            and bool(np.all(turns[n - q : n] == turns[n - 2 * q : n - q]))
        )

    def comes_back(q: int) -> float:
        return float(np.abs(sections[n] - sections[n - q]).sum())

    longer = [q for q in range(2, max_multiple + 1) if slides_alike(q)]
    strides = [1] * slides_alike(1) + sorted(longer, key=comes_back)[:1]
    window = FIT_PAIRS + 1
    for q in strides:
        orbit = shoot_slide(run, s, sections, n, q, tol)
        if orbit is None or not orbit.stable or orbit.regime != "slide":
            continue
        p = orbit.period_multiple
        if orbit.events["reversal"] * (q // p) != events.reversals[n - q : n].sum():
            continue
        on = np.array([orbit.xi, orbit.v])
        d_now, d_before = (float(np.abs(sections[k] - on).sum()) for k in (n, n - window * q))
        if d_now < d_before or d_now <= tol:
            return LongTerm("slide", p, n, 0.0, "shooting", orbit.reversals_per_period,
                            sections, orbit)  # fmt: skip
    return None


class _StateLooks:
    """The early stop of one engine state: when it is looked at (`looks`), and what a look
    at its run so far decides (`see`) -- the rule of `engine_state`, written once for a
    state run alone and for the states of a batch (`engine_batch_states`)."""

    def __init__(
        self,
        run: EngineRun,
        scenario: Scenario,
        *,
        periods: int,
        max_multiple: int,
        early_stop: bool,
    ) -> None:
        self.run, self.scenario = run, scenario
        self.periods, self.max_multiple = periods, max_multiple
        #: The run lengths [surface periods] at which the state is looked at.
        self.looks = look_periods(periods) if early_stop else [periods]
        #: The first run length at which a look may shoot (`shoot`).
        self.next_shot = FIRST_SHOT
        #: What the previous look settled on, if it did.
        self.named: tuple[str, int] | None = None
        #: The state's (long-term regime, engine message, periods run) once it stopped.
        self.result: tuple[LongTerm | None, str, int] | None = None

    def see(self, traj: Trajectory, ran: int) -> bool:
        """Look at the state's run of ``ran`` surface periods (one of `looks`): whether
        it stops here (then `result` holds what it settled on, or the engine's message)."""
        if not traj.ok:
            self.result = None, traj.message, ran
            return True
        if ran < self.periods:
            sections = engine_sections(traj)
            if not _may_have_settled(self.scenario, sections, self.max_multiple):
                self.named = None
                shot = self.shoot(traj, ran)
                if shot is None and not _out_of_reach(
                    self.scenario, sections, self.periods, self.max_multiple
                ):
                    return False
                lt = shot or engine_long_term(traj, max_multiple=self.max_multiple)
                self.result = lt, "", ran
                return True
        lt = engine_long_term(traj, max_multiple=self.max_multiple)
        if lt.regime == "not settled" and (shot := self.shoot(traj, ran)) is not None:
            self.result = shot, "", ran
            return True
        settled = (lt.regime, lt.period_multiple) if lt.regime != "not settled" else None
        if ran == self.periods or (settled is not None and settled == self.named):
            self.result = lt, "", ran
            return True
        self.named = settled
        return False

    def shoot(self, traj: Trajectory, ran: int) -> LongTerm | None:
        """`engine_shot` of the run so far, at the looks from `FIRST_SHOT` periods on
        spaced by `SHOT_SPACING`, and at the last; None at the others."""
        if ran < self.next_shot and ran < self.periods:
            return None
        self.next_shot = max(ran + 1, int(SHOT_SPACING * ran))
        return engine_shot(self.run, traj, max_multiple=self.max_multiple)

    def see_or_fail(self, traj: Trajectory, ran: int) -> bool:
        """`see`, where a look that raises stops the state with the error (as
        `_state_rows` makes a state that raises a failed row: no periods counted)."""
        try:
            return self.see(traj, ran)
        except Exception as exc:  # a failing state is a row, not a failed batch
            self.result = None, f"{type(exc).__name__}: {exc}", 0
            return True

    @property
    def stopped(self) -> tuple[LongTerm | None, str, int]:
        """`result`, once the state has stopped (its last look, at ``periods``, stops it)."""
        assert self.result is not None, "the state is still running"
        return self.result


def engine_state(
    run: EngineRun,
    scenario: Scenario,
    x0: float | None,
    v0: float | None,
    *,
    periods: int,
    max_multiple: int = 8,
    early_stop: bool = True,
) -> tuple[LongTerm | None, str, int]:
    """The long-term regime of one engine state (`engine_long_term`), the engine's
    message when its run failed, and the surface periods it ran.

    With ``early_stop`` the run goes in chunks -- one period at a time for the first
    `FIRST_LOOKS`, then `CHUNK_PERIODS` at a time (`look_periods`) -- of one resumable
    `engines.Run` (each chunk continues from the engine's own state, so the samples are
    those of one long run), and is looked at after each chunk. It stops at the first
    look where the whole run so far has settled, and settled on the same regime and
    period at the look before -- the regime the classifier names for a run of that many
    periods, as for a one-shot run of that length. One look is not enough: sections can
    repeat within `ENGINE_TOL` for a period of a transient (Omega 0.948, alpha 9.62, eta
    0.85, ``stretched``: a stick-slip "cycle" at period 15, a stick from period 16 on, in
    pymunk and mujoco-joint alike). A look that has not settled shoots (`engine_shot`, at
    the looks of `_StateLooks.shoot`): a shot that finds the orbit stops the state at
    once, settled by shooting -- the engine itself has repeated the orbit. It also stops,
    "not settled", at a look where the sections are out of reach of settling by
    ``periods`` (`_out_of_reach`); a state that does none of these runs all ``periods``. A
    look whose sections alone cannot have settled (`_may_have_settled`) skips the
    classification. Without ``early_stop``, it runs all ``periods`` and is looked at once
    (classified, and shot if not settled).
    """
    state = _StateLooks(
        run, scenario, periods=periods, max_multiple=max_multiple, early_stop=early_stop
    )
    with run.start(scenario, x0=x0, v0=v0) as engine_run:
        for ran in state.looks:
            if state.see(engine_run.advance(ran * scenario.period_b), ran):
                break
    return state.stopped


def engine_batch_states(
    run: EngineRun,
    states: list[tuple[Scenario, float | None, float | None]],
    *,
    periods: int,
    max_multiple: int = 8,
    early_stop: bool = True,
) -> list[tuple[LongTerm | None, str, int]]:
    """`engine_state` of each (scenario, x0, v0) of ``states``, run together as one batch
    of the engine (`EngineRun.start_batch`; the scenarios share their surface period, so
    every state has the same looks).

    At each look every state still running is looked at as `engine_state` looks at it,
    and the batch goes on until every state has stopped: a state that stopped goes on
    being stepped with the others, but what it settled on is its look's, so each state's
    result is the one `engine_state` gives on the same trajectory.

    Raises
    ------
    ValueError
        When the scenarios do not share their surface period, or the engine refuses the
        batch (`engines.Engine.start_batch`).
    """
    period = states[0][0].period_b
    if any(s.period_b != period for s, _, _ in states):
        raise ValueError(
            "states must share their surface period (one Omega), got "
            f"{sorted({s.period_b for s, _, _ in states})} s"
        )
    looked = [
        _StateLooks(run, s, periods=periods, max_multiple=max_multiple, early_stop=early_stop)
        for s, _, _ in states
    ]
    with run.start_batch(states) as batch:
        for ran in looked[0].looks:
            running = [k for k, state in enumerate(looked) if state.result is None]
            trajs = batch.advance(ran * period, read=running)  # a stopped state is not read
            seen = zip(running, trajs, strict=True)
            if all([looked[k].see_or_fail(traj, ran) for k, traj in seen]):
                break
    return [state.stopped for state in looked]


def look_periods(periods: int) -> list[int]:
    """The run lengths [surface periods] at which an early-stopping engine state is looked
    at: 1, 2, ..., `FIRST_LOOKS`, then every `CHUNK_PERIODS`, and ``periods`` last.

    >>> look_periods(27)
    [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 15, 20, 25, 27]
    >>> look_periods(3)
    [1, 2, 3]
    """
    looks = [
        *range(1, FIRST_LOOKS + 1),
        *range(FIRST_LOOKS + CHUNK_PERIODS, periods, CHUNK_PERIODS),
    ]
    return [k for k in looks if k < periods] + [periods]
