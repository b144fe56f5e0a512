"""What every plant declares (docs/platforms.md): its layout, its condition axes, its
dynamics, limits, proprioception and exteroception, its start state, what tracking error
means for it, the controllers that drive it and the scenario checks it needs.

A plant is a frozen object built from a scenario's ``[plant]`` table (kind and
parameters, ``wmbench.sim.plants.make_plant``); every method is batched over runs (a
leading axis B) and pure (arrays in, arrays out). The step loop
(``wmbench.protocols.episode``), replay logging, the rollouts and the error-shape shadow
plant call only these methods, so a plant added here runs through every protocol.

Conventions every plant keeps: the first three state components are the planar position
(two coordinates, m) and the heading or attitude angle (rad), so position and heading
errors mean the same thing on every robot; the exteroception arrives as ``z`` (B, C, 2)
and ``mask`` (B, C): one row per channel (a landmark's range and bearing, a position
fix's two coordinates).

Numerical core: numpy only.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from wmbench.errors import WmbenchError

if TYPE_CHECKING:
    from wmbench.config import AxisSet
    from wmbench.sim.reference import Path


@dataclass(frozen=True)
class Quantity:
    """One named component of a state, control or proprioception vector.

    ``unit`` is the column suffix (``m``, ``rad``, ``m_s``, ``rad_s``, ``N``); ``angle``:
    wrapped to (-pi, pi] and compared by wrapped difference; ``scale``: a learned
    feature reads value / scale (angles read sin and cos); ``feature``: the learned
    feature's name; ``cov``: the name of its EKF covariance diagonal entry.
    """

    name: str
    unit: str
    angle: bool = False
    scale: float = 1.0
    feature: str = ""
    cov: str = ""

    def col(self, infix: str = "") -> str:
        """The column of this quantity: ``x`` + infix + ``_m`` (``x_m``, ``x_true_m``)."""
        return f"{self.name}{infix}_{self.unit}"


@dataclass(frozen=True)
class Layout:
    """The shape of a plant's data: what an observer estimates (``state``, also the true
    state logged), the commands (``control``), the proprioceptive stream an observer is
    fed (``proprio``) and the exteroceptive channels (a position fix first when ``fix``,
    then one per landmark). ``id`` names the layout (a learned model runs only where its
    layout is)."""

    id: str
    state: tuple[Quantity, ...]
    control: tuple[Quantity, ...]
    proprio: tuple[Quantity, ...]
    proprio_suffix: str = "odo"
    fix: bool = False

    @property
    def n_state(self) -> int:
        return len(self.state)

    @property
    def n_control(self) -> int:
        return len(self.control)

    @property
    def n_proprio(self) -> int:
        return len(self.proprio)

    def n_channels(self, K: int) -> int:
        """Exteroceptive channels with a map of K landmarks."""
        return K + int(self.fix)

    def state_columns(self, infix: str = "") -> list[str]:
        return [q.col(infix) for q in self.state]

    def control_columns(self) -> list[str]:
        return [f"{q.name}_cmd" for q in self.control]

    def proprio_columns(self) -> list[str]:
        return [f"{q.name}_{self.proprio_suffix}" for q in self.proprio]

    def channel_columns(self, K: int) -> list[tuple[str, str, str]]:
        """Per channel: the columns of its two values and of its mask."""
        out = [("fix_x_m", "fix_z_m", "m_fix")] if self.fix else []
        return out + [(f"r{i}_m", f"b{i}_rad", f"m{i}") for i in range(K)]

    def landmark_count(self, columns: list[str]) -> int:
        """K of a table with these columns (the landmark mask columns m0, m1, ...)."""
        return sum(1 for c in columns if c.startswith("m") and c[1:].isdigit())

    @functools.cached_property
    def angles(self) -> np.ndarray:
        """(n_state,) bool: which state components are angles."""
        return np.array([q.angle for q in self.state])


@dataclass(frozen=True)
class Variant:
    """What one configuration of a plant reads and writes: its column layout, its
    condition axes, and which of those axes its proprioception and its exteroception read
    (a policy-coupled rollout's noise). A plant declares one per sensor configuration (the
    car has two: wheel encoders, or a yaw-rate gyro)."""

    layout: Layout
    axes: AxisSet
    proprio_axes: tuple[str, ...] = ()
    sensing_axes: tuple[str, ...] = ()


class Plant:
    """The interface of a plant (see the module docstring). Subclasses are frozen
    dataclasses holding the plant's parameters; the class variables say what it is."""

    kind: ClassVar[str]
    version: ClassVar[int]  # bump when the numbers of the plant or of its DR/EKF change
    can_crash: ClassVar[bool] = False  # a crash freezes the plant and is recorded
    path_tracking: ClassVar[bool] = True  # a planar pose follows a path (error shapes)
    controllers: ClassVar[dict[str, dict[str, Any]]]  # family -> parameter defaults
    default_controller: ClassVar[str]
    policy_controller: ClassVar[str]  # the time-indexed law of policy-coupled rollouts
    limits_keys: ClassVar[tuple[str, ...]] = ()  # the keys its [limits] table may hold
    n_streams: ClassVar[int] = 5  # child random streams per run (wmbench.sim.noise)

    # -- identity -------------------------------------------------------------------
    @property
    def variant(self) -> Variant:
        """Its layout and condition axes (a ``Variant`` of the plant's module)."""
        raise NotImplementedError

    @property
    def layout(self) -> Layout:
        return self.variant.layout

    @property
    def axes(self) -> AxisSet:
        return self.variant.axes

    def to_json(self) -> dict[str, Any]:
        """Kind, version and parameters (a scenario's key hashes it when it is not the
        unicycle)."""
        raise NotImplementedError

    @property
    def proprio_axes(self) -> tuple[str, ...]:
        """The condition axes its proprioception reads (a policy-coupled rollout's)."""
        return self.variant.proprio_axes

    @property
    def sensing_axes(self) -> tuple[str, ...]:
        """The condition axes its exteroception reads (a policy-coupled rollout's)."""
        return self.variant.sensing_axes

    @property
    def v_limits(self) -> tuple[float, float]:
        """Speed limits (lo, hi) m/s a commanded speed must respect."""
        raise NotImplementedError

    @property
    def omega_limits(self) -> tuple[float, float]:
        """Turn-rate range (lo, hi) rad/s (the spans of the control-aware scores)."""
        raise NotImplementedError

    # -- dynamics ---------------------------------------------------------------------
    def initial_command(self, B: int) -> np.ndarray:
        """(B, n_u) the command held before the first step (rate limits start from it)."""
        return np.zeros((B, self.layout.n_control))

    def clip(self, u: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Actuator limits: the command u (B, n_u) as it reaches the plant after u_prev."""
        raise NotImplementedError

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """x (B, n_x), clipped u (B, n_u) -> x' (B, n_x), over one step of dt s."""
        raise NotImplementedError

    def crashed(self, x: np.ndarray) -> np.ndarray:
        """(B,) bool: the state is a crash (only plants with ``can_crash``)."""
        return np.zeros(x.shape[0], dtype=bool)

    def start_state(self, path: Path) -> np.ndarray:
        """(B, n_x) the start state on the reference."""
        raise NotImplementedError

    # -- sensing ----------------------------------------------------------------------
    def proprioception(self, x: np.ndarray, u: np.ndarray, dt: float,
                       params: dict[str, np.ndarray], noise: np.ndarray,
                       dead: np.ndarray | None = None) -> np.ndarray:
        """What the observer is fed for the step of dt s from x under the applied u:
        (B, n_p).
        ``noise`` (B, n_p) standard normal; ``params`` the runs' condition values (B,);
        ``dead`` (B,) runs whose plant has crashed (a crashed plant rests)."""
        raise NotImplementedError

    def sense(self, x: np.ndarray, params: dict[str, np.ndarray], active: np.ndarray,
              in_outage: np.ndarray, noise: np.ndarray, landmarks: np.ndarray,
              extra: dict[str, np.ndarray], step: np.ndarray | int
              ) -> tuple[np.ndarray, np.ndarray]:
        """z (B, C, 2), mask (B, C) measured at true states x (B, n_x): active (B, K)
        landmark subset, in_outage (B,), noise (B, C, 2) ~ N(0, 1), landmarks (K, 2),
        ``extra`` the plant's further per-step draws (B,) each, ``step`` the log step."""
        raise NotImplementedError

    def extra_draws(self, rng_for: Any, n_steps: int) -> dict[str, np.ndarray]:
        """Further per-run draws (T,) each from the run's streams 5.. (none by default)."""
        return {}

    # -- the task ---------------------------------------------------------------------
    def reference_xy(self, path: Path) -> np.ndarray:
        """(B, N, 2) the reference positions in the plant's frame (the path by default)."""
        return path.xy

    def tracking_error(self, path: Path, pos: np.ndarray, kind: str, timing: str
                       ) -> np.ndarray:
        """(B, T) m the tracking error of positions pos (B, T, 2) (cross-track by default,
        ``kind`` the scenario's convention)."""
        from wmbench.sim.crosstrack import cross_track

        return cross_track(path.xy, pos, closed=path.closed, kind=kind)

    def effort(self, u_cmd: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(B,) rad^2/s^2: the mean squared turn rate of an episode (``effort_rad2_s2``)."""
        raise NotImplementedError

    def divergence(self, ct: np.ndarray, dead: np.ndarray | None, threshold: float
                   ) -> np.ndarray:
        """(B, T) bool: steps counted as diverged (tracking error above ``threshold`` m,
        or, on a plant that can crash, after its crash)."""
        out = ct > threshold
        return out if dead is None else out | dead

    def make_controller(self, name: str, path: Path, v_cmd: np.ndarray, n_steps: int,
                        **params):
        """A controller of one of ``controllers``' families driving this plant."""
        raise NotImplementedError

    def controller_kwargs(self, family: str, params: dict[str, Any], scenario) -> dict:
        """make_controller keyword arguments of ``family`` under a scenario (its
        ``[controller.FAMILY]`` ``params`` plus what the scenario fixes)."""
        return dict(params)

    def policy_reference(self, path: Path, v_cmd: np.ndarray, n_steps: int, kw: dict
                         ) -> np.ndarray:
        """(B, T, r) what the policy law reads per step (its time-indexed reference)."""
        raise NotImplementedError

    def policy_law(self, ref: np.ndarray, pose: np.ndarray, v_cmd: np.ndarray, kw: dict
                   ) -> np.ndarray:
        """The policy controller's command (n, n_u) from its reference rows (n, r) and
        the poses it sees (n, n_x), unclipped."""
        raise NotImplementedError

    def check_feasible(self, scenario, path: Path) -> None:
        """Reject a scenario this plant could not follow or sense (WmbenchError)."""


def positive(where: str, v: Any, lo: float = 0.0, hi: float | None = None,
             strict: bool = True) -> float:
    """A finite number above ``lo`` (at least ``lo`` unless ``strict``), at most ``hi``."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
        raise WmbenchError(f"{where} must be a finite number, got {v!r}")
    v = float(v)
    if (v <= lo if strict else v < lo) or (hi is not None and v > hi):
        rng = f"{'>' if strict else '>='} {lo:g}" + ("" if hi is None else f" and <= {hi:g}")
        raise WmbenchError(f"{where} must be {rng}, got {v:g}")
    return v


def known(table: dict, allowed, where: str) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise WmbenchError(f"{where}: unknown field(s) {', '.join(extra)} "
                           f"(known: {', '.join(sorted(allowed))})")
