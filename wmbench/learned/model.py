"""Residual networks: parameters, initialization, stacking and the sequence forward.

A single model's parameters are a dict of float32 tensors without a model axis
(``W_ih`` (F, 3H), ``b_ih`` (3H,), ...). For training, several models of one
architecture are *stacked*: every tensor gains a leading model axis M, and input
weights are padded to the full 42-column feature layout (rows of features a model
does not see are zero, and so are those input columns, so they never receive a
gradient: a padded model computes exactly what the compact one does).

GRU: W_ih (F, 3H), b_ih (3H), W_rz (H, 2H), b_rz (2H), W_n (H, H), b_n (H), W_o (H, n), b_o (n)
SSM: W_dbc (F, 3H) = [W_d | W_B | W_C], b_dbc (3H), W_in (F, H), A_log (H), W_o (H, n), b_o (n)

n is the plant's state width (the unicycle's 3: x, y, theta; the quadrotor's 6).
"""

from __future__ import annotations

import hashlib

import numpy as np
import torch
from torch import Tensor

from wmbench.learned.cells import (
    GRUSequence,
    LinearScan,
    gru_loop,
    gru_step,
    mm_rowwise,
    scan_loop,
    ssm_coeffs,
    ssm_step,
)
from wmbench.learned.checkpoints import INPUT_WEIGHTS, check_shapes, param_shapes
from wmbench.learned.features import all_feature_names, feature_index
from wmbench.learned.zoo import ArchSpec

VECTORS = ("b_ih", "b_rz", "b_n", "b_dbc", "A_log", "b_o")  # stored 1-D, stacked (M, 1, n)


def _seed_int(*parts: object) -> int:
    h = hashlib.sha256("|".join(map(str, parts)).encode()).digest()
    return int.from_bytes(h[:8], "little") & ((1 << 63) - 1)


def init_generator(arch: ArchSpec, seed: int) -> torch.Generator:
    """The init stream: depends on the network and the training seed, not the data."""
    from wmbench.config import canonical_json

    net = {k: v for k, v in arch.to_json().items() if k != "landmarks"}  # F carries K
    return torch.Generator().manual_seed(_seed_int("wmbench-init", canonical_json(net), seed))


def shuffle_rng(seed: int) -> np.random.Generator:
    """The minibatch order stream of a training seed."""
    return np.random.default_rng(_seed_int("wmbench-shuffle", seed))


INITS = ("normal", "uniform")
DTYPES = {"float32": torch.float32, "float64": torch.float64}


def init_params(arch: ArchSpec, F: int, seed: int, init: str = "uniform",
                dtype: str = "float32") -> dict[str, Tensor]:
    """docs/study.md: Observers initialization of one model with F input features.

    GRU, ``init="normal"`` (the authors'): every weight N(0, 1/(H + F)), biases zero;
    ``init="uniform"``: every weight and bias U(-1/sqrt(H), 1/sqrt(H)) (PyTorch's GRU
    default, wmbench's first choice). The draws are float32 either way (then cast to
    ``dtype``), so a float64 model starts from the same numbers as a float32 one.
    SSM: W_d, W_B, W_C, W_in ~ N(0, 1/F); b_d = -1, b_B = b_C = 1;
    A_log = softplus^-1(linspace(0.2, 1.5, H)). Non-selective: W_d = W_B = W_C = 0.
    Both: readout W_o ~ N(0, readout_std^2), b_o = 0, so an untrained model is within
    ~1e-3 of its anchor (``zero_readout`` makes it exactly the anchor).
    """
    g = init_generator(arch, seed)
    H = arch.hidden
    shapes = param_shapes(arch, F)
    p: dict[str, Tensor] = {}
    if arch.arch == "gru" and init == "normal":
        std = 1.0 / np.sqrt(H + F)
        for n in ("W_ih", "W_rz", "W_n"):
            p[n] = torch.randn(shapes[n], generator=g) * std
        for n in ("b_ih", "b_rz", "b_n"):
            p[n] = torch.zeros(shapes[n])
    elif arch.arch == "gru":
        k = 1.0 / np.sqrt(H)
        for n in ("W_ih", "W_rz", "W_n", "b_ih", "b_rz", "b_n"):
            p[n] = (torch.rand(shapes[n], generator=g) * 2 - 1) * k
    else:
        std = 1.0 / np.sqrt(F)
        p["W_dbc"] = torch.randn(shapes["W_dbc"], generator=g) * std
        p["W_in"] = torch.randn(shapes["W_in"], generator=g) * std
        if not arch.selective:
            p["W_dbc"].zero_()
        p["b_dbc"] = torch.cat([torch.full((H,), -1.0), torch.ones(H), torch.ones(H)])
        a = torch.linspace(0.2, 1.5, H, dtype=torch.float64)
        p["A_log"] = torch.log(torch.expm1(a)).float()
    if init not in INITS:
        raise ValueError(f"unknown init {init!r}; known: {INITS}")
    p["W_o"] = torch.randn(shapes["W_o"], generator=g) * arch.readout_std
    p["b_o"] = torch.zeros(arch.n_out)
    return {n: p[n].float().to(DTYPES[dtype]).contiguous() for n in shapes}


def zero_readout(params: dict[str, Tensor]) -> dict[str, Tensor]:
    """The same model with W_o = b_o = 0: its estimate is exactly its anchor's."""
    return {**params, "W_o": torch.zeros_like(params["W_o"]), "b_o": torch.zeros_like(params["b_o"])}


def check_params(params: dict[str, Tensor], arch: ArchSpec, F: int) -> str | None:
    """None if the tensors fit (arch, F); else a short reason."""
    return check_shapes(params, arch, F)


# ---------------------------------------------------------------------------- stacking
def stack(params: list[dict[str, Tensor]], names: list[list[str]], K: int = 8,
          plant: str = "unicycle") -> dict[str, Tensor]:
    """Stack single models (compact feature rows ``names[m]``) into padded (M, ...) tensors
    over the full layout of a K-landmark map of a plant layout."""
    full = len(all_feature_names(K, plant))
    out: dict[str, Tensor] = {}
    for n in params[0]:
        parts = []
        for p, nm in zip(params, names, strict=True):
            t = p[n]
            if n in INPUT_WEIGHTS:
                pad = t.new_zeros((full, t.shape[1]))
                pad[torch.from_numpy(feature_index(nm, K, plant))] = t
                t = pad
            parts.append(t[None] if n not in VECTORS else t[None, None])
        out[n] = torch.cat(parts).contiguous()
    return out


def unstack(stacked: dict[str, Tensor], m: int, names: list[str], K: int = 8,
            plant: str = "unicycle") -> dict[str, Tensor]:
    """Model m back to compact tensors (a copy)."""
    idx = torch.from_numpy(feature_index(names, K, plant))
    out = {}
    for n, t in stacked.items():
        t = t[m]
        if n in VECTORS:
            t = t[0]
        elif n in INPUT_WEIGHTS:
            t = t[idx]
        out[n] = t.detach().clone().contiguous()
    return out


# ---------------------------------------------------------------------------- forward
def residual_sequence(arch: str, P: dict[str, Tensor], x: Tensor,
                      sel: Tensor | None = None) -> Tensor:
    """Residuals r_t for whole sequences. x (M, B, T, F) -> (M, B, T, n).

    ``sel`` (M, 1, 1): 1 for selective SSMs, 0 for the non-selective ablation (it keeps
    W_d, W_B, W_C at zero by cutting their gradient). Uses the custom-backward
    scans when gradients are needed, the plain loops otherwise.
    """
    M, B, T, F = x.shape
    rows = x.reshape(M, B * T, F)
    grad = torch.is_grad_enabled()
    if arch == "gru":
        H = P["W_n"].shape[-1]
        gi = torch.baddbmm(P["b_ih"], rows, P["W_ih"])
        gi = gi.view(M, B, T, 3 * H).permute(2, 0, 1, 3).contiguous()
        fn = GRUSequence.apply if grad else gru_loop
        hs = fn(gi, P["W_rz"], P["b_rz"], P["W_n"], P["b_n"])  # (T, M, B, H)
        out = hs.permute(1, 2, 0, 3).reshape(M, B * T, H)
    else:
        H = P["W_in"].shape[-1]
        W_dbc = P["W_dbc"] if sel is None else P["W_dbc"] * sel
        a, b, C = ssm_coeffs(rows, W_dbc, P["b_dbc"], P["W_in"], P["A_log"])
        tm = lambda v: v.view(M, B, T, H).permute(2, 0, 1, 3).contiguous()  # noqa: E731
        hs = (LinearScan.apply if grad else scan_loop)(tm(a), tm(b))
        out = hs.permute(1, 2, 0, 3).reshape(M, B * T, H) * C
    return torch.baddbmm(P["b_o"], out, P["W_o"]).view(M, B, T, P["W_o"].shape[-1])


def residual_step(arch: str, P: dict[str, Tensor], h: Tensor, x: Tensor
                  ) -> tuple[Tensor, Tensor]:
    """One online step: h (M, B, H), x (M, B, F) -> (h', r (M, B, n)).

    Row-wise matmuls: a run's output does not depend on the other runs in the batch,
    bit for bit; it equals the (GEMM-based) sequence forward to float32 rounding.
    """
    mm = mm_rowwise
    if arch == "gru":
        gi = mm(P["b_ih"], x, P["W_ih"])
        h = gru_step(h, gi, P["W_rz"], P["b_rz"], P["W_n"], P["b_n"], mm=mm)[0]
        out = h
    else:
        a, b, C = ssm_coeffs(x, P["W_dbc"], P["b_dbc"], P["W_in"], P["A_log"], mm=mm)
        h = ssm_step(h, a, b)
        out = C * h
    return h, mm(P["b_o"], out, P["W_o"])


def as_stacked_single(params: dict[str, Tensor]) -> dict[str, Tensor]:
    """A compact single model with a model axis of 1 (no padding), for online use."""
    return {n: (t[None, None] if n in VECTORS else t[None]).contiguous() for n, t in params.items()}


OTHER_WEIGHT = 0.1  # weight of a plant's further state components (velocities, rates)


def loss_per_model(res: Tensor, anchor: Tensor, target: Tensor, heading_weight: float
                   ) -> Tensor:
    """The study's loss per model: mean |p_est - p|^2 + w * mean(1 - cos(theta_est - theta));
    a plant with more state components (the quadrotor's velocities and rate) adds
    OTHER_WEIGHT * mean |their error|^2.

    res, anchor, target (M, B, T, n) -> (M,).
    """
    est = anchor + res
    d = est[..., :2] - target[..., :2]
    pos = (d * d).sum(-1).mean((1, 2))
    head = (1 - torch.cos(est[..., 2] - target[..., 2])).mean((1, 2))
    if est.shape[-1] == 3:
        return pos + heading_weight * head
    o = est[..., 3:] - target[..., 3:]
    return pos + heading_weight * head + OTHER_WEIGHT * (o * o).sum(-1).mean((1, 2))
