"""Training of the residual observers: datasets -> stacked training -> checkpoints.

Models that share an architecture and a dataset size train *together*: their
parameters are stacked on a leading model axis and one batched forward/backward
serves all of them. Each model keeps its own data (its curriculum and anchor),
its own minibatch order (from its seed), its own global grad-norm clip and its
own Adam moments and learning rate, so stacking changes no model's arithmetic:
a model trained alone or in a stack gets the same weights (tests check this).
Independent stacks run in parallel worker processes (one torch thread each).

Artifacts: ``checkpoint`` (one row per tensor) and ``train_history`` (one row per
epoch), both under the checkpoint key.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from wmbench.learned.datasets import Dataset
from wmbench.learned.features import full_features
from wmbench.learned.zoo import ModelEntry

ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8
CLIP_EPS = 1e-6  # as torch.nn.utils.clip_grad_norm_


@dataclass(frozen=True)
class Job:
    """One model to train: its zoo entry, checkpoint key, and its datasets' keys."""

    entry: ModelEntry
    key: str
    train_key: str
    val_key: str

    @property
    def name(self) -> str:
        return self.entry.name


# ---------------------------------------------------------------------------- grouping
def _group_key(j: Job) -> tuple:
    e = j.entry
    return (e.arch.arch, e.arch.hidden, e.arch.landmarks, e.arch.plant, e.curriculum.n_train,
            e.curriculum.n_val, e.data.steps, e.train.epochs, e.train.batch,
            e.train.heading_weight, e.train.dtype)


# Wall time of one (minibatch x step) of a stack of M models, a + b M microseconds on one
# torch thread, by cell and dtype: fitted to `train_stack` timings of the paper zoo's
# stacks (float64: GRU 4 and 5 models 450 / 519 us; SSM 1, 2, 4, 6 and 8 models 94 to
# 661 us) and to docs/performance.md "Training" (float32). A GRU stack pays for its
# per-step loop once whatever M, an SSM stack almost only per model.
STACK_COST_US = {("gru", "float64"): (174.0, 69.0), ("ssm", "float64"): (15.0, 81.0),
                 ("gru", "float32"): (91.0, 43.0), ("ssm", "float32"): (5.0, 42.0)}


def estimated_cost(group: Sequence[Job]) -> float:
    """Estimated seconds of a stack (``STACK_COST_US``)."""
    e = group[0].entry
    batches = e.train.epochs * math.ceil(e.curriculum.n_train / e.train.batch)
    a, b = STACK_COST_US.get((e.arch.arch, e.train.dtype), (100.0, 60.0))
    return batches * e.data.steps * (a + b * len(group)) * 1e-6


def makespan(groups: Sequence[Sequence[Job]], workers: int) -> float:
    """Estimated wall time of ``groups`` handed out in order, each to the first free one
    of ``workers`` (what the executors do with training tasks)."""
    import heapq

    free = [0.0] * max(1, workers)
    for g in groups:
        heapq.heapreplace(free, free[0] + estimated_cost(g))
    return max(free)


def make_groups(jobs: Sequence[Job], workers: int = 1, max_stack: int = 16) -> list[list[Job]]:
    """Stacks of jobs that can share a forward, largest first; split so workers stay busy.

    First one stack per shareable group (at most ``max_stack`` models), halved while there
    are fewer stacks than workers; then, while it shortens the estimated ``makespan`` on
    ``workers``, the one split (the last k models of a stack into a stack of their own)
    that shortens it most. Which stack a model trains in never changes its weights.
    """
    groups: dict[tuple, list[Job]] = {}
    for j in jobs:
        groups.setdefault(_group_key(j), []).append(j)
    out = []
    for g in groups.values():
        for i in range(0, len(g), max_stack):
            out.append(g[i: i + max_stack])
    while len(out) < workers and max(len(g) for g in out) > 1:
        out.sort(key=estimated_cost, reverse=True)
        big = next(g for g in out if len(g) > 1)
        out.remove(big)
        half = (len(big) + 1) // 2
        out += [big[:half], big[half:]]

    def order(gs):
        return sorted(gs, key=estimated_cost, reverse=True)

    out = order(out)
    if workers > 1:
        best = makespan(out, workers)
        for _ in range(len(jobs)):
            tries = [order([*out[:i], g[:-k], g[-k:], *out[i + 1:]])
                     for i, g in enumerate(out) for k in range(1, len(g) // 2 + 1)]
            scored = [(makespan(t, workers), n, t) for n, t in enumerate(tries)]
            if not scored:
                break
            span, _, split = min(scored, key=lambda x: (x[0], x[1]))
            if span >= best * (1 - 1e-3):
                break
            best, out = span, split
    return out


# ---------------------------------------------------------------------------- training
def _has_fix(plant: str) -> bool:
    from wmbench.sim.plants import layout

    return layout(plant).fix


def _tensors(ds: Dataset, anchor: str, names: list[str], dtype: str = "float32"):
    """Padded features (N, T, F_full) with unseen columns zeroed (the unicycle's F_full =
    4 K + 10), anchor and target, in ``dtype``."""
    import torch

    from wmbench.learned.features import feature_index

    npd = np.dtype(dtype)
    plant = ds.layout_id
    x = full_features(ds.u_odo, ds.z, ds.mask, ds.anchors[anchor],
                      ds.p_diag if anchor == "ekf" else None, ds.dt, npd, plant)
    keep = np.zeros(x.shape[-1], dtype=bool)
    K = ds.z.shape[2] - int(_has_fix(plant))
    keep[feature_index(names, K, plant)] = True
    x[..., ~keep] = 0.0
    return (torch.from_numpy(x), torch.from_numpy(ds.anchors[anchor].astype(npd)),
            torch.from_numpy(ds.target.astype(npd)))


def train_stack(jobs: Sequence[Job], data: dict[str, Dataset], on_epoch=None
                ) -> list[dict[str, Any]]:
    """Train a stack of compatible jobs together. Returns one result dict per job.

    ``data`` maps dataset keys to arrays; ``on_epoch(name, epoch, epochs, train, val, best)``.
    """
    import torch

    from wmbench.learned.model import (
        init_params,
        loss_per_model,
        residual_sequence,
        shuffle_rng,
        stack,
        unstack,
    )

    t0 = time.perf_counter()
    e0 = jobs[0].entry
    arch = e0.arch.arch
    M = len(jobs)
    names = [j.entry.arch.feature_names() for j in jobs]
    K = e0.arch.landmarks
    cache: dict[tuple, tuple] = {}

    def tensors(key: str, j: Job, nm: list[str]):
        ck = (key, j.entry.arch.anchor, tuple(nm))
        if ck not in cache:
            cache[ck] = _tensors(data[key], j.entry.arch.anchor, nm, e0.train.dtype)
        return cache[ck]

    train_t = [tensors(j.train_key, j, nm) for j, nm in zip(jobs, names, strict=True)]
    val_t = [tensors(j.val_key, j, nm) for j, nm in zip(jobs, names, strict=True)]
    xv, av, yv = (torch.stack([v[i] for v in val_t]) for i in range(3))
    P = stack([init_params(j.entry.arch, len(nm), j.entry.seed, j.entry.train.init,
                           j.entry.train.dtype) for j, nm in
               zip(jobs, names, strict=True)], names, K, e0.arch.plant)
    for p in P.values():
        p.requires_grad_(True)
    sel = None
    if arch == "ssm":
        sel = torch.tensor([1.0 if j.entry.arch.selective else 0.0 for j in jobs]).view(M, 1, 1)
    tdt = {"float32": torch.float32, "float64": torch.float64}[e0.train.dtype]
    lr = torch.tensor([j.entry.train.lr for j in jobs], dtype=tdt)
    clip = torch.tensor([j.entry.train.grad_clip for j in jobs], dtype=tdt)
    hw = e0.train.heading_weight
    m1 = {n: torch.zeros_like(p) for n, p in P.items()}
    m2 = {n: torch.zeros_like(p) for n, p in P.items()}
    rngs = [shuffle_rng(j.entry.seed) for j in jobs]
    N, batch, epochs = e0.curriculum.n_train, e0.train.batch, e0.train.epochs
    b1, b2 = ADAM_BETAS

    def bcast(v: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        return v.view(M, *([1] * (like.dim() - 1)))

    def validate() -> torch.Tensor:
        with torch.no_grad():
            return loss_per_model(residual_sequence(arch, P, xv, sel), av, yv, hw)

    init_val = validate()
    best_val = torch.full((M,), math.inf)
    best_epoch = [0] * M
    best = {n: p.detach().clone() for n, p in P.items()}
    history: list[list[dict[str, Any]]] = [[{"epoch": 0, "train_loss": None,
                                             "val_loss": float(init_val[m]), "best": False,
                                             "wall_s": 0.0}] for m in range(M)]
    step = 0
    for epoch in range(1, epochs + 1):
        perms = [r.permutation(N) for r in rngs]
        tr_sum = torch.zeros(M, dtype=torch.float64)
        for lo in range(0, N, batch):
            idx = [torch.from_numpy(p[lo: lo + batch]) for p in perms]
            x = torch.stack([t[0][i] for t, i in zip(train_t, idx, strict=True)])
            anc = torch.stack([t[1][i] for t, i in zip(train_t, idx, strict=True)])
            tgt = torch.stack([t[2][i] for t, i in zip(train_t, idx, strict=True)])
            for p in P.values():
                p.grad = None
            loss = loss_per_model(residual_sequence(arch, P, x, sel), anc, tgt, hw)
            loss.sum().backward()
            with torch.no_grad():
                sq = sum(p.grad.pow(2).reshape(M, -1).sum(1) for p in P.values())
                coef = (clip / (sq.sqrt() + CLIP_EPS)).clamp(max=1.0)
                step += 1
                bc1, bc2 = 1 - b1**step, 1 - b2**step
                for n, p in P.items():
                    g = p.grad * bcast(coef, p)
                    m1[n].mul_(b1).add_(g, alpha=1 - b1)
                    m2[n].mul_(b2).addcmul_(g, g, value=1 - b2)
                    denom = (m2[n].sqrt() / math.sqrt(bc2)).add_(ADAM_EPS)
                    p.sub_(bcast(lr / bc1, p) * m1[n] / denom)
            tr_sum += loss.detach().double() * len(idx[0])
        val = validate()
        improved = val < best_val
        with torch.no_grad():
            for n, p in P.items():
                best[n][improved] = p.detach()[improved]
        wall = time.perf_counter() - t0
        for m in range(M):
            if improved[m]:
                best_val[m], best_epoch[m] = val[m], epoch
            history[m].append({"epoch": epoch, "train_loss": float(tr_sum[m] / N),
                               "val_loss": float(val[m]), "best": bool(improved[m]),
                               "wall_s": round(wall, 3)})
            if on_epoch is not None:
                on_epoch(jobs[m].name, epoch, epochs, float(tr_sum[m] / N), float(val[m]),
                         bool(improved[m]))
    wall = time.perf_counter() - t0
    out = []
    for m, j in enumerate(jobs):
        params = unstack(best, m, names[m], K, e0.arch.plant)
        out.append({"key": j.key, "params": {n: t.numpy() for n, t in params.items()},
                    "history": history[m], "best_epoch": best_epoch[m],
                    "best_val": float(best_val[m]), "init_val": float(init_val[m]),
                    "wall_s": wall / M, "stack": [jj.name for jj in jobs]})
    return out


# ---------------------------------------------------------------------------- tables
def training_tables(job: Job, res: dict[str, Any]) -> tuple[dict[str, pa.Table], dict[str, Any]]:
    """The checkpoint and train_history tables of a trained model, and its manifest extras."""
    from wmbench.learned.checkpoints import params_table, weights_sha256

    params = {n: np.asarray(v, dtype=np.dtype(job.entry.train.dtype))
              for n, v in res["params"].items()}
    sc = job.entry.scenario
    kind = "unicycle" if sc is None else sc.plant.kind
    plant = {} if kind == "unicycle" else {"plant": [kind] * len(res["history"])}
    hist = pa.table({
        "model": [job.name] * len(res["history"]),
        "epoch": pa.array([h["epoch"] for h in res["history"]], pa.int64()),
        "train_loss": pa.array([h["train_loss"] for h in res["history"]], pa.float64()),
        "val_loss": pa.array([h["val_loss"] for h in res["history"]], pa.float64()),
        "best": pa.array([h["best"] for h in res["history"]], pa.bool_()),
        "wall_s": pa.array([h["wall_s"] for h in res["history"]], pa.float64()),
        **plant,
    })
    extra = {"model": job.name, "best_epoch": res["best_epoch"],
             "best_val_loss": res["best_val"], "init_val_loss": res["init_val"],
             "feature_width": len(job.entry.arch.feature_names()),
             "n_params": int(sum(v.size for v in params.values())),
             "trained_with": res["stack"], "weights_sha256": weights_sha256(params)}
    ckpt = params_table(params)
    if kind != "unicycle":
        ckpt = ckpt.append_column("plant", pa.array([kind] * ckpt.num_rows, pa.string()))
    return {"train_history": hist, "checkpoint": ckpt}, extra
