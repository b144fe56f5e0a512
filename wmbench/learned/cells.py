"""Recurrent cells of the residual observers, stacked over a leading model axis M.

Every tensor carries a model axis so that several models (seeds, anchors,
curricula of one architecture) train in one batched forward. One step of a
cell is a plain function used both online (one time step) and inside the
sequence forward, so the two agree by construction; the sequence forwards are
custom autograd functions whose backward runs the adjoint recurrence without
recording a graph per step, and accumulates the weight gradients in one
batched matmul after the loop.

Shapes: M models, B runs, T steps, F features, H hidden units.
"""

from __future__ import annotations

import torch
from torch import Tensor


# ---------------------------------------------------------------------------- matmuls
def mm_fast(b: Tensor | None, x: Tensor, W: Tensor) -> Tensor:
    """x (M, N, F) @ W (M, F, K) (+ b (M, 1, K)): one batched GEMM (training)."""
    return torch.bmm(x, W) if b is None else torch.baddbmm(b, x, W)


ROW_BLOCK = 64  # rows per fixed-shape GEMM of the online step
COL_BLOCK = 8  # the online step's GEMM outputs are padded to a multiple of this many columns


def mm_rowwise(b: Tensor | None, x: Tensor, W: Tensor) -> Tensor:
    """The same product, computed so that each row's result never depends on the others.

    A GEMM's rounding can depend on how many rows it is given, so the rows are padded
    to a multiple of ROW_BLOCK and multiplied block by block, every block an identical
    (ROW_BLOCK x F) @ (F x K) GEMM (one batched call). Its rounding can also depend on a
    row's place in the block when K is not a multiple of the kernel's column tile (the
    readout's K = 3 in float64, 6 or 7 in float32: a run's last bits then changed with
    the seeds chunked beside it), so W and b are padded with zero columns to a multiple of
    COL_BLOCK and the extra columns dropped. A run's output is then bit-identical whatever
    other runs share its batch (tests/learned/test_row_invariance.py), and about 2-3x
    faster than one GEMM per row.
    """
    M, N, F = x.shape
    K = W.shape[-1]
    if M > 1:  # training-time stacks never get here; kept general and simple
        return torch.cat([mm_rowwise(None if b is None else b[m:m + 1], x[m:m + 1],
                                     W[m:m + 1]) for m in range(M)])
    if K % COL_BLOCK:
        pad = (0, COL_BLOCK - K % COL_BLOCK)
        return mm_rowwise(None if b is None else torch.nn.functional.pad(b, pad), x,
                          torch.nn.functional.pad(W, pad))[..., :K]
    nfull, rest = divmod(N, ROW_BLOCK)
    x = x.contiguous()
    out = x.new_empty((1, N, K))
    if nfull:  # full blocks: views, no copy
        torch.bmm(x[0, : nfull * ROW_BLOCK].view(nfull, ROW_BLOCK, F), W.expand(nfull, F, K),
                  out=out[0, : nfull * ROW_BLOCK].view(nfull, ROW_BLOCK, K))
    if rest:  # the last rows, padded to one more identical block
        tail = x.new_zeros((1, ROW_BLOCK, F))
        tail[0, :rest] = x[0, nfull * ROW_BLOCK:]
        out[0, nfull * ROW_BLOCK:] = torch.bmm(tail, W)[0, :rest]
    return out if b is None else out.add_(b)


# ---------------------------------------------------------------------------- GRU
# The authors' variant: the reset gate multiplies h before the candidate's linear map,
#   r, z = sigmoid(gi_rz + h W_rz + b_rz),  n = tanh(gi_n + (r * h) W_n + b_n),
#   h' = (1 - z) * n + z * h,                with gi = x W_ih + b_ih precomputed.


def gru_step(h: Tensor, gi: Tensor, W_rz: Tensor, b_rz: Tensor, W_n: Tensor, b_n: Tensor,
             mm=mm_fast) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """One GRU step. h (M, B, H), gi (M, B, 3H), W_rz (M, H, 2H), b_rz (M, 1, 2H),
    W_n (M, H, H), b_n (M, 1, H). Returns h', rz (M, B, 2H), n (M, B, H), r * h."""
    H = h.shape[-1]
    rz = torch.sigmoid(mm(b_rz, h, W_rz).add_(gi[..., : 2 * H]))
    rh = rz[..., :H] * h
    n = torch.tanh(mm(b_n, rh, W_n).add_(gi[..., 2 * H:]))
    h_new = torch.addcmul(n, rz[..., H:], h - n)
    return h_new, rz, n, rh


def gru_loop(gi: Tensor, W_rz: Tensor, b_rz: Tensor, W_n: Tensor, b_n: Tensor) -> Tensor:
    """Sequence forward without autograd: gi (T, M, B, 3H) -> hidden states (T, M, B, H)."""
    T, M, B, _ = gi.shape
    H = W_n.shape[-1]
    hs = gi.new_empty((T, M, B, H))
    h = gi.new_zeros((M, B, H))
    for t in range(T):
        h = gru_step(h, gi[t], W_rz, b_rz, W_n, b_n)[0]
        hs[t] = h
    return hs


class GRUSequence(torch.autograd.Function):
    """hs = GRU over gi (T, M, B, 3H) from h_{-1} = 0; gradients for gi and the weights."""

    @staticmethod
    def forward(ctx, gi, W_rz, b_rz, W_n, b_n):
        T, M, B, _ = gi.shape
        H = W_n.shape[-1]
        hs = gi.new_empty((T, M, B, H))
        rzs = gi.new_empty((T, M, B, 2 * H))
        ns = gi.new_empty((T, M, B, H))
        rhs = gi.new_empty((T, M, B, H))
        h = gi.new_zeros((M, B, H))
        for t in range(T):
            h, rzs[t], ns[t], rhs[t] = gru_step(h, gi[t], W_rz, b_rz, W_n, b_n)
            hs[t] = h
        ctx.save_for_backward(hs, rzs, ns, rhs, W_rz, W_n)
        return hs

    @staticmethod
    def backward(ctx, g_hs):
        hs, rzs, ns, rhs, W_rz, W_n = ctx.saved_tensors
        T, M, B, H = hs.shape
        W_rz_t, W_n_t = W_rz.transpose(1, 2), W_n.transpose(1, 2)
        d_gi = g_hs.new_empty((T, M, B, 3 * H))
        dh = g_hs.new_zeros((M, B, H))
        zero = g_hs.new_zeros((M, B, H))
        for t in range(T - 1, -1, -1):
            dh = dh + g_hs[t]
            h_prev = hs[t - 1] if t > 0 else zero
            rz, n = rzs[t], ns[t]
            r, z = rz[..., :H], rz[..., H:]
            da_n = (dh * (1 - z)) * (1 - n * n)
            d_rh = torch.bmm(da_n, W_n_t)
            da_r = (d_rh * h_prev) * r * (1 - r)
            da_z = (dh * (h_prev - n)) * z * (1 - z)
            dg = d_gi[t]
            dg[..., :H] = da_r
            dg[..., H: 2 * H] = da_z
            dg[..., 2 * H:] = da_n
            dh = torch.baddbmm(torch.addcmul(dh * z, d_rh, r), dg[..., : 2 * H], W_rz_t)
        h_prev_all = torch.cat([zero[None], hs[:-1]], 0)  # (T, M, B, H)
        flat = lambda a: a.permute(1, 3, 0, 2).reshape(M, a.shape[-1], T * B)  # noqa: E731
        rows = lambda a: a.permute(1, 0, 2, 3).reshape(M, T * B, a.shape[-1])  # noqa: E731
        d_rz, d_n = rows(d_gi[..., : 2 * H]), rows(d_gi[..., 2 * H:])
        g_W_rz = torch.bmm(flat(h_prev_all), d_rz)
        g_W_n = torch.bmm(flat(rhs), d_n)
        # Bias sums as matmuls too: a (T, B) reduction's order would depend on M.
        ones = d_gi.new_ones((M, 1, T * B))
        return d_gi, g_W_rz, torch.bmm(ones, d_rz), g_W_n, torch.bmm(ones, d_n)


# ---------------------------------------------------------------------------- SSM
# Selective diagonal SSM: delta = softplus(x W_d + b_d), B = x W_B + b_B, C = x W_C + b_C,
# A = -softplus(A_log), h' = exp(delta A) h + (delta B) (x W_in), y = (C h') W_o + b_o.
# Everything but the recurrence depends on x alone, so it is computed for all steps at
# once; the recurrence is the linear scan h_t = a_t h_{t-1} + b_t.


def ssm_coeffs(x: Tensor, W_dbc: Tensor, b_dbc: Tensor, W_in: Tensor, A_log: Tensor,
               mm=mm_fast) -> tuple[Tensor, Tensor, Tensor]:
    """x (M, N, F) -> decay a, input b, output gate C, each (M, N, H) (N = any rows).

    W_dbc (M, F, 3H) = [W_d | W_B | W_C], b_dbc (M, 1, 3H), W_in (M, F, H), A_log (M, 1, H).
    """
    H = W_in.shape[-1]
    pre = mm(b_dbc, x, W_dbc)
    u = mm(None, x, W_in)
    delta = torch.nn.functional.softplus(pre[..., :H])
    A = -torch.nn.functional.softplus(A_log)
    a = torch.exp(delta * A)
    b = delta * pre[..., H: 2 * H] * u
    return a, b, pre[..., 2 * H:]


def ssm_step(h: Tensor, a: Tensor, b: Tensor) -> Tensor:
    """h' = a * h + b (all (M, B, H))."""
    return torch.addcmul(b, a, h)


def scan_loop(a: Tensor, b: Tensor) -> Tensor:
    """h_t = a_t h_{t-1} + b_t from h_{-1} = 0; a, b (T, ...) -> h (T, ...)."""
    hs = torch.empty_like(b)
    h = torch.zeros_like(b[0])
    for t in range(b.shape[0]):
        h = ssm_step(h, a[t], b[t])
        hs[t] = h
    return hs


class LinearScan(torch.autograd.Function):
    """The linear recurrence of the SSM with its adjoint as backward (time axis first)."""

    @staticmethod
    def forward(ctx, a, b):
        hs = scan_loop(a, b)
        ctx.save_for_backward(a, hs)
        return hs

    @staticmethod
    def backward(ctx, g_hs):
        a, hs = ctx.saved_tensors
        T = a.shape[0]
        G = torch.empty_like(g_hs)
        g = g_hs[T - 1]
        G[T - 1] = g
        for t in range(T - 2, -1, -1):
            g = torch.addcmul(g_hs[t], a[t + 1], g)
            G[t] = g
        g_a = torch.empty_like(a)
        g_a[0] = 0
        g_a[1:] = G[1:] * hs[:-1]
        return g_a, G
