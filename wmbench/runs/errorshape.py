"""The ``errorshape`` artifact (per shape metrics) and ``errorshape_steps`` (traces)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.protocols.errorshape import SHAPES, run_error_shapes
from wmbench.runs.base import Unit, UnitStatus, plan
from wmbench.store.store import Store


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


def errorshape_unit(cfg: ErrorShapeSettings) -> Unit:
    return Unit("errorshape", {"protocol": "errorshape", **asdict(cfg)}, label="error shapes")


def ensure_errorshape(store: Store, cfg: ErrorShapeSettings, force: bool = False) -> UnitStatus:
    u = errorshape_unit(cfg)
    cached, todo = plan(store, [u], force, also=("errorshape_steps",))
    if cached:
        return UnitStatus(u, "cached")
    t0 = time.perf_counter()
    r = run_error_shapes(**asdict(cfg))
    wall = time.perf_counter() - t0
    S, T = r["states"].shape[:2]
    steps = pa.table({
        "shape": np.repeat(r["shape"], T), "step": np.tile(np.arange(T), S),
        "x_true_m": r["states"][..., 0].ravel(), "y_true_m": r["states"][..., 1].ravel(),
        "x_seen_m": r["seen"][..., 0].ravel(), "y_seen_m": r["seen"][..., 1].ravel(),
        "lat_err_m": r["lat_err"].ravel(), "ct_m": r["ct"].ravel(),
    })
    table = pa.table({k: r[k] for k in ("shape", "pos_rmse_m", "head_rmse_rad", "ct_rmse_m",
                                        "ct_max_m")})
    assert list(table.column("shape").to_pylist()) == list(SHAPES)
    store.write("errorshape_steps", u.key, steps, u.config, wall_s=wall, extra={"label": u.label})
    store.write(u.kind, u.key, table, u.config, wall_s=wall, extra={"label": u.label})
    return UnitStatus(u, "computed", table.num_rows)
