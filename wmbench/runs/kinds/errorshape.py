"""Error shapes: the shadow-plant experiment (equal position RMSE, unequal tracking), one
row per injected error shape and its per-step companion."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.runs.base import (
    _NOTICK,
    BuildContext,
    Output,
    Sizing,
    Tick,
    UnitBase,
    plant_column,
)

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

VERSION = 2  # bump when the numbers could change


@dataclass(frozen=True)
class ErrorShapeSettings:
    n_steps: int = 220
    pos_rmse: float = 0.30  # m
    heading_bias: float = 0.10  # rad
    outage_len: int = 14
    outage_period: int = 45
    persist: int = 20  # steps a post-outage displacement lasts
    hf_period: int = 4  # steps
    slow_period: int = 110  # steps

    def __post_init__(self) -> None:
        if not 20 <= self.n_steps <= 100_000:
            raise WmbenchError(f"--steps must be in 20..100000, got {self.n_steps}")
        if not 0 < self.pos_rmse <= 5:
            raise WmbenchError(f"--pos-rmse must be in (0, 5] m, got {self.pos_rmse}")
        if not abs(self.heading_bias) <= np.pi:
            raise WmbenchError(f"--heading-bias must be within ±pi rad, got {self.heading_bias}")
        if not 1 <= self.outage_len < self.outage_period:
            raise WmbenchError("--outage-len must be >= 1 and below --outage-period")
        if self.persist < 1 or self.hf_period < 2 or self.slow_period < 2:
            raise WmbenchError("--persist must be >= 1 and the periods >= 2 steps")

    def options(self) -> str:
        d, out = ErrorShapeSettings(), ""
        for f, opt in (("n_steps", "--steps"), ("pos_rmse", "--pos-rmse"),
                       ("heading_bias", "--heading-bias"), ("persist", "--persist")):
            if getattr(self, f) != getattr(d, f):
                out += f" {opt} {getattr(self, f)}"
        return out


@dataclass(frozen=True)
class ErrorShapeUnit(UnitBase):
    """The error-shape experiment (shadow plant) for one set of settings."""

    kind: ClassVar[str] = "errorshape"
    companions: ClassVar[tuple[str, ...]] = ("errorshape_steps",)
    settings: ErrorShapeSettings
    scenario: Scenario = None  # type: ignore[assignment]  # None: the default

    def __post_init__(self) -> None:
        if self.scenario is None:
            from wmbench.scenario import load_scenario

            object.__setattr__(self, "scenario", load_scenario())
        plant = self.scenario.plant
        if not plant.path_tracking:
            raise WmbenchError(f"the error-shape experiment needs a path-tracking robot; the "
                               f"{plant.kind} plant of scenario {self.scenario.name!r} follows "
                               "a time-parameterized reference")

    @property
    def config(self):
        return {"protocol": "errorshape", "version": VERSION,
                **asdict(self.settings), "scenario": self.scenario.to_json()}

    @property
    def label(self) -> str:
        return f"error shapes ({self.scenario.name})"

    @property
    def slot(self) -> str:
        return f"errorshape|{self.scenario.name}|{self.settings.n_steps}"

    def command(self) -> str:
        from wmbench.scenario import DEFAULT

        sc = "" if self.scenario.name == DEFAULT else f" --scenario {self.scenario.name}"
        return "wmbench errorshape" + sc + self.settings.options()


@dataclass(frozen=True)
class ErrorShapeTask:
    unit: ErrorShapeUnit

    label = "error shapes"
    ticks = 1

    @property
    def produces(self) -> list:
        return [self.unit]

    def run(self, tick: Tick = _NOTICK) -> list[Output]:
        from wmbench.protocols.errorshape import SHAPES, run_error_shapes

        t0 = time.perf_counter()
        r = run_error_shapes(self.unit.scenario, **asdict(self.unit.settings))
        wall = time.perf_counter() - t0
        S, T = r["states"].shape[:2]
        sc = self.unit.scenario
        x, y = sc.layout.state_columns("_true")[:2]
        xs, ys = sc.layout.state_columns("_seen")[:2]
        plant = {k: [v] * (S * T) for k, v in plant_column(sc).items()}
        steps = pa.table({
            "shape": np.repeat(r["shape"], T), "step": np.tile(np.arange(T), S),
            x: r["states"][..., 0].ravel(), y: r["states"][..., 1].ravel(),
            xs: r["seen"][..., 0].ravel(), ys: r["seen"][..., 1].ravel(),
            "lat_err_m": r["lat_err"].ravel(), "ct_m": r["ct"].ravel(), **plant,
        })
        table = pa.table({**{k: r[k] for k in ("shape", "pos_rmse_m", "head_rmse_rad",
                                               "ct_rmse_m", "ct_max_m")},
                          **{k: [v] * S for k, v in plant_column(sc).items()}})
        assert list(table.column("shape").to_pylist()) == list(SHAPES)
        tick()
        return [Output(self.unit.key, 0, 1, {"errorshape_steps": steps, "errorshape": table}, wall)]


def build(ctx: BuildContext, units: list[ErrorShapeUnit], size: Sizing) -> list:
    """One task per error-shape unit (it is small)."""
    return [ErrorShapeTask(u) for u in units]
