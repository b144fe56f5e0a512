"""Training and validation data of the residual observers (docs/study.md: Training data). numpy only.

An expert (the scenario's default controller on the true pose, as in the replay
trajectories of ``simulate``: pure pursuit in ``paper``) drives each trajectory under
its own domain-randomized condition. Trajectory i of a split ("train" or "val") is drawn
from the streams ``learned-data:<split>`` / ``params|run`` / i, so

* every curriculum shares the same base trajectories (standard-200 is the first
  200 of standard-300, and longblackout-300 and deployment-matched-300 differ
  from standard-300 only in the carved outages: a matched-data comparison), and
* validation trajectories come from an independent stream.

A curriculum then carves one extra contiguous outage into a random
``extra_fraction`` of the trajectories (stream ``curriculum:<name>``) by zeroing z
and mask over the window; states, targets and odometry are untouched. The DR and
EKF anchors are computed last, on the carved measurements, with each
trajectory's own condition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.observers.analytic import EKF, DeadReckoning
from wmbench.observers.protocol import ObserverContext
from wmbench.protocols.episode import run_episodes
from wmbench.protocols.replay import run_observer
from wmbench.sim.noise import draw_run, run_seed_sequence, stack_world
from wmbench.vocabulary import ANCHORS

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

DATA_SCHEMA = 2  # 2: the scenario (world, expert, randomization) is part of the config
# The order of the domain-randomization draws (docs/study.md: Training data); the ranges come from the
# scenario's [expert.randomization] (uniform; integers inclusive).
RANDOMIZED = ("sig_v", "sig_w", "slip", "gyro_bias", "sig_r", "sig_b", "dropout_len",
              "dropout_period", "n_landmarks")
INTEGER_PARAMS = ("dropout_len", "dropout_period", "n_landmarks")


def expert_controller(scenario) -> str:
    """The controller that drives a scenario's expert trajectories (its default one; for a
    scenario driven by a learned policy, the policy's own expert, the built-in controller
    it imitates; for a plug-in controller, the plant's default)."""
    if scenario.controller in scenario.plant.controllers:
        return scenario.controller
    from wmbench.learned.policy import load_policies

    table = load_policies().get(scenario.controller)
    expert = table.get("expert", "kanayama") if table is not None else None
    return expert if expert in scenario.plant.controllers else \
        scenario.plant.default_controller


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset: ``n`` expert trajectories of ``steps`` steps, carved or not."""

    split: str  # "train" | "val"
    n: int
    steps: int
    timing: str
    carving: dict[str, Any] | None = None
    carve_stream: str | None = None
    scenario: Scenario | None = None  # world, expert and randomization
    draw_stream: str | None = None  # None: the split's shared trajectories; else its own

    def __post_init__(self) -> None:
        if self.split not in ("train", "val"):
            raise ValueError(self.split)

    def config(self) -> dict[str, Any]:
        return {"protocol": "learned-data", "split": self.split, "trajectories": self.n,
                "steps": self.steps, "timing": self.timing,
                "controller": expert_controller(self.scenario),
                "expert_path": "randomized", "carving": self.carving,
                "carve_stream": self.carve_stream, "scenario": self.scenario.to_json(),
                "data_schema": DATA_SCHEMA, "anchors": anchor_versions(),
                **({"draw_stream": self.draw_stream} if self.draw_stream else {})}

    def label(self) -> str:
        what = f"+{self.carve_stream}" if self.carve_stream else "standard"
        own = f", own draw {self.draw_stream}" if self.draw_stream else ""
        return f"{self.split} {self.n} x {self.steps} steps ({what}{own}, {self.scenario.name})"


def anchor_versions() -> dict[str, int]:
    """The code versions of the analytic anchors a dataset stores (part of its key)."""
    return {"dr": DeadReckoning.version, "ekf": EKF.version}


def dataset_spec(entry, split: str) -> DatasetSpec:
    """The training or validation set of a zoo entry (wmbench.learned.zoo.ModelEntry)."""
    cur, sc = entry.curriculum, entry.scenario
    steps = entry.data.steps
    if split == "train":
        carving = cur.carving()
        return DatasetSpec("train", cur.n_train, steps, entry.data.timing, carving,
                           cur.name if carving else None, sc,
                           cur.name if cur.draw == "own" else None)
    return DatasetSpec("val", cur.n_val, steps, entry.data.timing, scenario=sc)


def draw_params(rng: np.random.Generator, scenario) -> dict[str, float]:
    """One domain-randomized condition (the scenario's ranges, drawn in the plant's axis
    order: the unicycle's is RANDOMIZED; integer axes inclusive)."""
    from wmbench.scenario import randomized

    ranges = scenario.randomization_ranges()
    axes = scenario.plant.axes.by_name
    out: dict[str, float] = {}
    for p in randomized(scenario.plant):
        lo, hi = ranges[p]
        out[p] = (float(rng.integers(int(lo), int(hi) + 1)) if axes[p].integer
                  else float(rng.uniform(lo, hi)))
    out["sensor_range"] = scenario.sensor_range
    return out


@dataclass(frozen=True)
class Dataset:
    """Arrays of one dataset artifact. N trajectories, T steps, C channels, n state and p
    proprioception components (the plant's layout; the unicycle's C = K, n = 3, p = 2)."""

    target: np.ndarray  # (N, T, n) true state each estimate is scored against
    pose0: np.ndarray  # (N, n) true start state (the observers' init)
    u_odo: np.ndarray  # (N, T, p)
    z: np.ndarray  # (N, T, C, 2) after carving
    mask: np.ndarray  # (N, T, C) bool, after carving
    extra: np.ndarray  # (N, T) bool, inside the carved extra outage
    anchors: dict[str, np.ndarray]  # "dr", "ekf": (N, T, n) anchor estimates
    p_diag: np.ndarray  # (N, T, n) EKF covariance diagonal
    params: dict[str, np.ndarray]  # per trajectory condition, (N,) each
    dt: float  # s, the scenario's time step
    landmarks: np.ndarray  # (K, 2) m, the scenario's map
    plant: Any = None  # the scenario's plant (None: the unicycle)

    @property
    def n(self) -> int:
        return self.target.shape[0]

    @property
    def layout_id(self) -> str:
        return "unicycle" if self.plant is None else self.plant.layout.id

    def context(self) -> ObserverContext:
        return ObserverContext.from_params(self.params, self.landmarks, self.dt, self.plant)


def carve(mask: np.ndarray, z: np.ndarray, carving: dict[str, Any] | None, stream: str | None,
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero z and mask over one extra outage window in a random share of trajectories.

    ``carving["carve"]``: ``exact`` (default) carves round(fraction N) trajectories chosen
    at random; ``bernoulli`` (the authors') carves each trajectory with probability
    fraction. mask (N, T, K), z (N, T, K, 2). Returns new (mask, z, extra (N, T) bool).
    """
    N, T = mask.shape[:2]
    extra = np.zeros((N, T), dtype=bool)
    if carving is None:
        return mask.copy(), z.copy(), extra
    rng = np.random.default_rng(run_seed_sequence(f"curriculum:{stream}", "carve", 0))
    if carving.get("carve", "exact") == "bernoulli":
        chosen = np.flatnonzero(rng.random(N) < carving["extra_fraction"])
    else:
        chosen = np.sort(rng.permutation(N)[: int(round(carving["extra_fraction"] * N))])
    for i in chosen:
        if carving.get("extra_choices"):
            length = int(rng.choice(carving["extra_choices"]))
        else:
            lo, hi = carving["extra_len"]
            length = int(rng.integers(lo, hi + 1))
        length = min(length, T)
        start = int(rng.integers(0, T - length + 1))
        extra[i, start: start + length] = True
    return mask & ~extra[..., None], np.where(extra[..., None, None], 0.0, z), extra


def simulate(spec: DatasetSpec, tick=lambda n=1: None) -> Dataset:
    """Generate one dataset's arrays (expert rollouts, carving, anchors); ticks 3 x steps."""
    n, T, split, sc = spec.n, spec.steps, spec.split, spec.scenario
    protocol = f"learned-data:{split}" + (f":{spec.draw_stream}" if spec.draw_stream else "")
    rows, runs = [], []
    for i in range(n):
        rows.append(draw_params(np.random.default_rng(run_seed_sequence(protocol, "params", i)),
                                sc))
        runs.append(draw_run(rows[-1], run_seed_sequence(protocol, "run", i), T, sc,
                             randomize_path=True))
    world = stack_world(rows, runs)
    log, _ = run_episodes(world, sc, expert_controller(sc), spec.timing, None,
                          progress=lambda k: tick())
    mask, z, extra = carve(log.mask, log.z, spec.carving, spec.carve_stream)
    ctx = ObserverContext.from_params(world.params, sc.landmark_xy, sc.dt, sc.plant)
    pose0 = log.states[:, 0].copy()
    dr, _ = run_observer(DeadReckoning(), pose0, ctx, log.u_odo, z, mask,
                         progress=lambda k: tick())
    ekf, states = run_observer(EKF(), pose0, ctx, log.u_odo, z, mask,
                               keep_after=range(T), progress=lambda k: tick())
    p_diag = np.stack([np.diagonal(states[k]["P"], axis1=1, axis2=2) for k in range(T)], 1)
    return Dataset(target=log.target, pose0=pose0, u_odo=log.u_odo, z=z, mask=mask,
                   extra=extra, anchors={"dr": dr, "ekf": ekf}, p_diag=p_diag,
                   params=dict(world.params), dt=sc.dt, landmarks=sc.landmark_xy,
                   plant=sc.plant)


def _layout(plant):
    from wmbench.sim.plants import UNICYCLE

    return (plant or UNICYCLE).layout


def to_table(ds: Dataset) -> pa.Table:
    """Per-step wide table: traj, step, targets, proprioception, channels, anchors, P diag,
    start state, params (columns named by the plant's layout; another plant than the
    unicycle adds ``plant``)."""
    N, T = ds.target.shape[:2]
    lay = _layout(ds.plant)
    K = ds.mask.shape[2] - int(lay.fix)
    cols: dict[str, Any] = {"traj": np.repeat(np.arange(N), T), "step": np.tile(np.arange(T), N)}
    flat = lambda a: a.reshape(N * T, *a.shape[2:])  # noqa: E731
    tg = flat(ds.target)
    cols |= {c: tg[:, i] for i, c in enumerate(lay.state_columns("_true"))}
    uo = flat(ds.u_odo)
    cols |= {c: uo[:, i] for i, c in enumerate(lay.proprio_columns())}
    z, m = flat(ds.z), flat(ds.mask)
    for i, (c0, c1, cm) in enumerate(lay.channel_columns(K)):
        cols[c0], cols[c1], cols[cm] = z[:, i, 0], z[:, i, 1], m[:, i]
    cols["extra_outage"] = flat(ds.extra)
    for a in ANCHORS:
        p = flat(ds.anchors[a])
        cols |= {f"{a}_{c}": p[:, i] for i, c in enumerate(lay.state_columns())}
    pd = flat(ds.p_diag)
    cols |= {f"ekf_{q.cov}": pd[:, i] for i, q in enumerate(lay.state)}
    for j, c in enumerate(lay.state_columns("0")):
        cols[c] = np.repeat(ds.pose0[:, j], T)
    for p, v in ds.params.items():
        cols[p] = np.repeat(v, T)
    if ds.plant is not None and ds.plant.kind != "unicycle":
        cols["plant"] = [ds.plant.kind] * (N * T)
    return pa.table(cols)


def from_table(t: pa.Table, spec: DatasetSpec, key: str = "?") -> Dataset:
    """Arrays back from a dataset artifact (validated against the spec's shape)."""
    n, T = spec.n, spec.steps
    where = f"artifact dataset/{key}"
    if t.num_rows != n * T:
        raise WmbenchError(f"{where} is corrupted (rows {t.num_rows} != {n * T}); "
                           "rerun with --force")
    sc = spec.scenario
    lay = sc.layout
    K = lay.landmark_count(t.column_names)
    try:
        col = lambda c: t.column(c).to_numpy().reshape(n, T)  # noqa: E731
        st = lambda *cs: np.stack([col(c) for c in cs], -1)  # noqa: E731
        chans = lay.channel_columns(K)
        return Dataset(
            target=st(*lay.state_columns("_true")),
            pose0=st(*lay.state_columns("0"))[:, 0],
            u_odo=st(*lay.proprio_columns()),
            z=np.stack([st(a, b) for a, b, _ in chans], 2),
            mask=st(*[m for _, _, m in chans]).astype(bool),
            extra=col("extra_outage").astype(bool),
            anchors={a: st(*[f"{a}_{c}" for c in lay.state_columns()]) for a in ANCHORS},
            p_diag=st(*[f"ekf_{q.cov}" for q in lay.state]),
            params={p: col(p)[:, 0] for p in sc.axes.names}, dt=sc.dt,
            landmarks=sc.landmark_xy, plant=sc.plant,
        )
    except (KeyError, ValueError, pa.ArrowException) as e:
        raise WmbenchError(f"{where} is corrupted ({str(e).splitlines()[0][:120]}); "
                           "rerun with --force") from None


def load_dataset(store, unit) -> Dataset:
    """A stored dataset unit (``wmbench.runs.kinds.learned.DatasetUnit``) as arrays."""
    return from_table(store.read("dataset", unit.key), unit.spec, unit.key)
