"""A behaviour-cloned policy: a small float64 MLP imitating an expert controller.

Inputs, per run and step (``features``): the reference of the scenario's Kanayama law
(its time-indexed reference pose, ``timing`` and feed-forward as the scenario sets them:
``[controller.kanayama]``) seen from the pose the controller is shown: the reference
position in the robot frame (ex, ey), the heading error (sin, cos), the reference speed
and turn rate. Output: the plant's command (v, omega), unclipped (the plant clips it).

Training data (docs/controllers.md, "The behaviour-cloned policy"): the ``trajectories``
the policy's ``expert`` controller (default Kanayama) drives with the true pose in the
scenario, for the entry's conditions and seeds. Each logged step is relabelled: the expert
is asked again at ``copies`` poses, the logged one and ``copies - 1`` perturbed by
Gaussian noise of ``noise`` = (m, rad) std, so the policy also learns what the expert does
off its own path (what it meets when an estimate drives it; DART-style noise injection,
with the expert as the oracle). Full-batch Adam on the mean squared command error, in
float64 on one thread from ``seed``: the same config and data give the same bytes.

Inference (``BCPolicy``) is batch-first, one torch call per step for all runs, each
product row-invariant (``wmbench.learned.cells.mm_rowwise``), so a run's commands never
depend on the other runs in its batch.

Entries: ``[policy.NAME]`` tables of configs/models.toml (``load_policies``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wmbench.errors import WmbenchError
from wmbench.sim.geometry import wrap

if TYPE_CHECKING:
    from wmbench.scenario import Scenario

POLICY_VERSION = 1  # bump when features, the network or training change
FEATURES = ("ex_m", "ey_m", "sin_eth", "cos_eth", "v_ref_m_s", "w_ref_rad_s")
TENSORS = ("W1", "b1", "W2", "b2", "W3", "b3")
ENTRY = "wmbench.learned.policy:BCPolicy"


# ---------------------------------------------------------------------------- entries
@dataclass(frozen=True)
class PolicyEntry:
    """One behaviour-cloned policy of configs/models.toml, in the scenario it is trained
    in. Its checkpoint key hashes ``config()`` and its data's keys, never the name."""

    name: str
    scenario: Scenario
    expert: str = "kanayama"
    conditions: tuple[str, ...] = ("nominal", "compound")
    seeds: int = 8
    hidden: int = 32
    epochs: int = 300
    lr: float = 3e-3
    noise: tuple[float, float] = (0.15, 0.15)  # m, rad
    copies: int = 4
    seed: int = 0
    description: str = ""

    def config(self) -> dict[str, Any]:
        return {"protocol": "policy-bc", "version": POLICY_VERSION, "features": list(FEATURES),
                "expert": self.expert, "hidden": self.hidden, "epochs": self.epochs,
                "lr": self.lr, "noise": list(self.noise), "copies": self.copies,
                "seed": self.seed, "dtype": "float64"}

    def train_command(self) -> str:
        from wmbench.scenario import DEFAULT

        sc = "" if self.scenario.name == DEFAULT else f" --scenario {self.scenario.name}"
        return f"wmbench train --policy {self.name}{sc}"


POLICY_FIELDS = {"expert", "conditions", "seeds", "hidden", "epochs", "lr", "noise", "copies",
                 "seed", "description"}


def load_policies(path=None) -> dict[str, dict[str, Any]]:
    """The ``[policy.*]`` tables of the models file (name -> its table, validated)."""
    from wmbench.config import read_toml
    from wmbench.learned.zoo import default_models_path

    p = path or default_models_path()
    raw = read_toml(p, "models file").get("policy") or {}
    if not isinstance(raw, dict):
        raise WmbenchError(f"{p}: [policy] must be a table of policies")
    out = {}
    for name, t in raw.items():
        if not isinstance(t, dict):
            raise WmbenchError(f"{p}: [policy.{name}] must be a table")
        extra = sorted(set(t) - POLICY_FIELDS)
        if extra:
            raise WmbenchError(f"{p}: [policy.{name}] has unknown field(s) {extra} "
                               f"(known: {', '.join(sorted(POLICY_FIELDS))})")
        out[str(name)] = dict(t)
    return out


def policy_entry(name: str, scenario: Scenario, table: dict[str, Any] | None = None,
                 where: str = "models.toml") -> PolicyEntry:
    """The entry ``name`` in ``scenario`` (its table from the models file by default)."""
    if table is None:
        tables = load_policies()
        if name not in tables:
            raise WmbenchError(f"unknown policy {name!r}; known: {', '.join(tables) or 'none'}")
        table = tables[name]
    w = f"{where}: [policy.{name}]"
    t = dict(table)

    def integer(k: str, lo: int, hi: int, default: int) -> int:
        v = t.get(k, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise WmbenchError(f"{w} {k} must be an integer in {lo}..{hi}, got {v!r}")
        return int(v)

    def number(v: Any, k: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                or v < 0:
            raise WmbenchError(f"{w} {k} must be a finite number >= 0, got {v!r}")
        return float(v)

    if "kanayama" not in scenario.plant.controllers:
        raise WmbenchError(f"policy {name!r}: its features read the Kanayama reference, which "
                           f"the {scenario.plant.kind} plant of scenario {scenario.name!r} has not")
    expert = t.get("expert", "kanayama")
    if expert not in scenario.plant.controllers:
        raise WmbenchError(f"{w} expert must be a built-in controller of the "
                           f"{scenario.plant.kind} plant ({', '.join(scenario.plant.controllers)})"
                           f", got {expert!r}")
    conds = t.get("conditions", ["nominal", "compound"])
    if isinstance(conds, str):
        conds = [conds]
    if not isinstance(conds, list) or not conds or not all(isinstance(c, str) for c in conds):
        raise WmbenchError(f"{w} conditions must be a list of condition names")
    noise = t.get("noise", [0.15, 0.15])
    if not isinstance(noise, list) or len(noise) != 2:
        raise WmbenchError(f"{w} noise must be [m, rad]")
    lr = number(t.get("lr", 3e-3), "lr")
    if lr <= 0:
        raise WmbenchError(f"{w} lr must be > 0")
    return PolicyEntry(name=name, scenario=scenario, expert=str(expert),
                       conditions=tuple(conds), seeds=integer("seeds", 1, 10_000, 8),
                       hidden=integer("hidden", 1, 1024, 32),
                       epochs=integer("epochs", 1, 100_000, 300), lr=lr,
                       noise=(number(noise[0], "noise"), number(noise[1], "noise")),
                       copies=integer("copies", 1, 64, 4), seed=integer("seed", 0, 2**31, 0),
                       description=str(t.get("description", "")))


# ---------------------------------------------------------------------------- features
def reference_controller(scenario: Scenario, path, v_cmd: np.ndarray, n_steps: int):
    """The scenario's Kanayama law on ``path``: its state holds the time-indexed reference
    the features read."""
    return scenario.make_controller("kanayama", path, v_cmd, n_steps)


def reference_rows(ref_ctrl, state: dict[str, np.ndarray], k, v_cmd: np.ndarray
                   ) -> np.ndarray:
    """(B, 5): reference x, y, heading, speed and turn rate at step k (an int, or one step
    per run (B,))."""
    b = np.arange(state["ref"].shape[0])
    ref = state["ref"][b, k]
    if ref_ctrl.timing == "path":
        v_ref, w_ref = state["v_ref"][b, k], state["w_ref"][b, k]
    else:
        v_ref = v_cmd
        w_ref = v_cmd * state["kappa"][b, k]
    return np.concatenate([ref, v_ref[:, None], w_ref[:, None]], axis=1)


def features(rows: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(B, F) the policy's inputs from reference rows (B, 5) and the poses seen (B, n)."""
    dx, dy = rows[:, 0] - pose[:, 0], rows[:, 1] - pose[:, 1]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    eth = wrap(rows[:, 2] - pose[:, 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, np.sin(eth), np.cos(eth),
                     rows[:, 3], rows[:, 4]], axis=1)


# ---------------------------------------------------------------------------- network
def init_params(F: int, H: int, m: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"W1": rng.normal(0, 1 / np.sqrt(F), (F, H)), "b1": np.zeros(H),
            "W2": rng.normal(0, 1 / np.sqrt(H), (H, H)), "b2": np.zeros(H),
            "W3": rng.normal(0, 1e-2, (H, m)), "b3": np.zeros(m)}


def forward_train(p: dict, x):
    import torch

    h = torch.tanh(x @ p["W1"] + p["b1"])
    h = torch.tanh(h @ p["W2"] + p["b2"])
    return h @ p["W3"] + p["b3"]


def forward_rowwise(p: dict, x: np.ndarray) -> np.ndarray:
    """The network on rows x (N, F), one batched call, each row's output independent of
    the others (mm_rowwise)."""
    import torch

    from wmbench.learned.cells import mm_rowwise

    t = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float64))[None]
    with torch.no_grad():
        h = torch.tanh(mm_rowwise(p["b1"], t, p["W1"]))
        h = torch.tanh(mm_rowwise(p["b2"], h, p["W2"]))
        out = mm_rowwise(p["b3"], h, p["W3"])
    return out[0].numpy().copy()


def torch_params(params: dict[str, np.ndarray]) -> dict:
    """Inference tensors: weights (1, F, K), biases (1, 1, K), float64."""
    import torch

    out = {}
    for n in TENSORS:
        a = np.asarray(params[n], dtype=np.float64)
        out[n] = torch.from_numpy(a.reshape(1, *a.shape) if n.startswith("W")
                                  else a.reshape(1, 1, -1).copy())
    return out


def check_params(params: dict[str, np.ndarray]) -> str | None:
    if set(params) != set(TENSORS):
        return f"tensors {sorted(params)} != expected {sorted(TENSORS)}"
    if params["W1"].shape[0] != len(FEATURES):
        return f"feature width {params['W1'].shape[0]}, the policy needs {len(FEATURES)}"
    for n, a in params.items():
        if not np.isfinite(a).all():
            return f"tensor {n} has non-finite values"
    return None


# ---------------------------------------------------------------------------- training
def training_set(entry: PolicyEntry, logs) -> tuple[np.ndarray, np.ndarray]:
    """(X (N, F), Y (N, m)): every logged step of ``logs`` (LogArrays of the expert's
    trajectories) at the logged pose and ``copies - 1`` perturbed ones, labelled by the
    expert. The noise is drawn from the entry's seed (the same data, the same set)."""
    sc = entry.scenario
    B, T = logs.states.shape[:2]
    C = entry.copies
    path = sc.make_path(T, overrides=logs.path).take(np.tile(np.arange(B), C))
    v = np.tile(logs.speed, C)
    expert = sc.make_controller(entry.expert, path, v, T)
    ref = reference_controller(sc, path, v, T)
    rng = np.random.default_rng([entry.seed, 0x5043])
    noise = rng.standard_normal((T, C * B, 2))
    noise[:, :B] = 0.0  # copy 0: the pose the expert saw
    es, rs = expert.init(C * B), ref.init(C * B)
    X, Y = [], []
    for k in range(T):
        pose = np.tile(logs.states[:, k], (C, 1))
        pose[:, :2] += entry.noise[0] * noise[k, :, :1]
        pose[:, 2] = wrap(pose[:, 2] + entry.noise[1] * noise[k, :, 1])
        es, u = expert.act(es, pose, k)
        X.append(features(reference_rows(ref, rs, k, v), pose))
        Y.append(u)
    return np.concatenate(X), np.concatenate(Y)


def train(entry: PolicyEntry, X: np.ndarray, Y: np.ndarray, tick=None
          ) -> tuple[dict[str, np.ndarray], list[float]]:
    """Full-batch Adam on the mean squared command error: the parameters and the training
    loss of every epoch (epoch 0 the untrained network's)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        p0 = init_params(X.shape[1], entry.hidden, Y.shape[1], entry.seed)
        p = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in p0.items()}
        x = torch.from_numpy(np.ascontiguousarray(X, dtype=np.float64))
        y = torch.from_numpy(np.ascontiguousarray(Y, dtype=np.float64))
        opt = torch.optim.Adam(list(p.values()), lr=entry.lr)
        losses = []
        for _ in range(entry.epochs):
            opt.zero_grad()
            loss = ((forward_train(p, x) - y) ** 2).mean()
            losses.append(float(loss.detach()))
            loss.backward()
            opt.step()
            if tick is not None:
                tick()
        with torch.no_grad():
            losses.append(float(((forward_train(p, x) - y) ** 2).mean()))
        return {k: v.detach().numpy().copy() for k, v in p.items()}, losses
    finally:
        torch.set_num_threads(threads)


# ---------------------------------------------------------------------------- controller
class BCPolicy:
    """The behaviour-cloned policy as a controller (``init(B)``, ``act(state, pose, k)``)
    and as a time-indexed law for policy-coupled rollouts (``policy_reference``,
    ``policy_law``)."""

    version = POLICY_VERSION
    plants = ("unicycle",)
    linearized_as = "kanayama"  # the replay's predicted cross-track uses its expert's gains

    def __init__(self, path, v_cmd, n_steps, *, params, scenario):
        why = check_params(params)
        if why is not None:
            raise WmbenchError(f"policy checkpoint does not fit the policy: {why}")
        self.v_cmd = np.asarray(v_cmd, dtype=float)
        self.ref = reference_controller(scenario, path, self.v_cmd, n_steps)
        self.p = torch_params(params)

    def init(self, batch: int) -> dict[str, np.ndarray]:
        return self.ref.init(batch)

    def act(self, state, pose, k):
        rows = reference_rows(self.ref, state, k, self.v_cmd)
        return state, forward_rowwise(self.p, features(rows, pose))

    def target_point(self, state, k) -> np.ndarray:
        return state["ref"][:, k, :2]

    # the time-indexed law of policy-coupled rollouts (wmbench.protocols.rollout)
    def policy_reference(self) -> np.ndarray:
        """(B, T, 5) the reference rows of every step."""
        st = self.init(len(self.v_cmd))
        T = st["ref"].shape[1]
        return np.stack([reference_rows(self.ref, st, k, self.v_cmd) for k in range(T)],
                        axis=1)

    def policy_law(self, rows: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """The command (n, m) from reference rows (n, 5) and the poses seen (n, 3)."""
        return forward_rowwise(self.p, features(rows, pose))


class PolicyProvider:
    """The learned policies of configs/models.toml as controller names (entry point
    ``wmbench.controllers``: ``bc`` and any other ``[policy.*]``)."""

    def names(self) -> list[str]:
        try:
            return list(load_policies())
        except WmbenchError:
            return []

    def resolve(self, name: str, scenario=None):
        from wmbench.controllers.registry import ControllerSpec
        from wmbench.observers.registry import code_version

        try:
            tables = load_policies()
        except WmbenchError:
            return None
        if name not in tables:
            return None
        if scenario is None:
            from wmbench.scenario import load_scenario

            scenario = load_scenario()
        if scenario.plant.kind not in BCPolicy.plants:
            raise WmbenchError(f"controller {name!r} does not drive the {scenario.plant.kind} "
                               f"plant of scenario {scenario.name!r} (it drives: "
                               f"{', '.join(BCPolicy.plants)})")
        entry = policy_entry(name, scenario, tables[name])
        return ControllerSpec(name=name, entry=ENTRY, kwargs={},
                              version=code_version(BCPolicy),
                              description=entry.description or "behaviour-cloned policy",
                              policy=entry)
