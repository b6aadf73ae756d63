"""An example third-party engine adapter for stickslip: installed in the test session only.

A package plugs an adapter into stickslip by naming it in the ``stickslip.engines``
entry-point group (``[project.entry-points."stickslip.engines"]`` in its pyproject.toml;
here the test session's ``stickslip_example_plugin-0.1.0.dist-info/entry_points.txt``).
The "engine" is this module itself: a velocity-level Coulomb solver, the step a
rigid-body engine takes for one frictional contact -- the plate moves by its secant
velocity, the block keeps the plate's velocity if the friction that needs is within
mu N, else gets mu N against the slip -- with the spring explicit (semi-implicit Euler by
default; its one declared setting, ``integrator``, also offers explicit Euler). It follows
the `engines.base.Engine` contract rule by rule, as any adapter must.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from engines.base import Capabilities, Engine, RunSpec, Stepper, explicit_spring_switch
from engines.settings import Setting, SettingsSpace
from reference import Trajectory

__all__ = ["EulerEngine"]


class EulerEngine(Engine):
    """The wiper system as one velocity-level Coulomb contact, stepped by semi-implicit
    Euler (rules 1-4: name, package, distribution, capabilities)."""

    name = "example-euler"
    package = "stickslip_example_plugin"
    distribution = "stickslip-example-plugin"
    capabilities = Capabilities(
        native_static_kinetic=False,
        friction_modes=("kinetic", "static", "switch"),
        notes="One coefficient per step; mu_s != mu_k only by the switch. No stick flag.",
    )
    #: Rules 18-19: the settings a user may change, and the tuned profile's changes.
    settings_space = SettingsSpace(
        Setting("integrator", "semi-implicit", "the position update: with the new velocity "
                "('semi-implicit') or the old one ('explicit', which gains energy)",
                choices=("semi-implicit", "explicit")),
    )  # fmt: skip
    tuned_settings: ClassVar[dict[str, str]] = {}  # semi-implicit: the best, and the default

    def _start(self, spec: RunSpec, meta: dict[str, Any]) -> Stepper:
        return _EulerStepper(spec, meta)


class _EulerStepper(Stepper):
    """A run in progress (rules 5-12): the block's state, the coefficient and the samples.
    Both profiles are the same model: the tuned profile changes nothing (rule 19)."""

    def __init__(self, spec: RunSpec, meta: dict[str, Any]) -> None:
        s = spec.scenario
        self.spec, self.meta = spec, meta
        self.rule = explicit_spring_switch(spec) if spec.friction == "switch" else None
        self.mu = spec.mu_start
        self.x, self.v, self.s_prev = spec.x0, spec.v0, float(s.plate_velocity(0.0))
        self.records = 0
        self.rows = [(spec.x0, spec.v0)]
        self.friction: list[float] = []
        self.explicit = spec.settings["integrator"] == "explicit"
        meta["settings"] = dict(spec.settings)

    def advance(self, records: int) -> None:
        spec = self.spec
        s, dt, every = spec.scenario, spec.dt, spec.record_every
        first = self.records * every
        t = np.arange(first, records * every + 1, dtype=np.float64) * dt
        plate_v = (np.diff(s.plate_position(t)) / dt).tolist()
        m, k, normal = s.mass, s.stiffness, s.F_s / s.mu_s
        x, v, mu, s_prev, f = self.x, self.v, self.mu, self.s_prev, 0.0
        lag = 1.0 if self.explicit else 0.0  # explicit Euler moves with the old velocity
        for r in range(self.records + 1, records + 1):
            for i in range((r - 1) * every - first, r * every - first):
                plate = plate_v[i]
                if self.rule is not None:
                    mu = self.rule(x, v, plate, s_prev)
                    s_prev = plate
                need = m * (plate - v) / dt + k * x  # the friction that holds the block on
                bound = mu * normal
                f = need if abs(need) <= bound else bound * np.sign(need)
                dv = dt * (f - k * x) / m
                x += dt * (v + (1.0 - lag) * dv)
                v += dv
            self.rows.append((x, v))
            self.friction.append(f)
            self.records = r
        self.x, self.v, self.mu, self.s_prev = x, v, mu, s_prev

    def trajectory(self) -> Trajectory:
        spec = self.spec
        s = spec.scenario
        t = np.arange(0, self.records * spec.record_every + 1, spec.record_every) * spec.dt
        x, v = np.array(self.rows).T
        friction = np.array(self.friction[:1] + self.friction)  # the start repeats step 1's
        return Trajectory(scenario=s, t=t, x=x.copy(), v=v.copy(), x_b=s.plate_position(t),
                          v_b=s.plate_velocity(t), friction=friction, meta=self.meta)  # fmt: skip
