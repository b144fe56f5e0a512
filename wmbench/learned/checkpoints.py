"""Checkpoint artifacts: tensors as rows, their content hash, and reading them back (torch-free).

A checkpoint table has one row per tensor (``tensor`` name, ``shape``, ``values``).
``weights_sha256`` hashes names, shapes, dtypes and bytes in name order; it is
written into the checkpoint's manifest and bound into every downstream key by the
planner, so retrained weights change every number computed from them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping

import numpy as np
import pyarrow as pa

from wmbench.errors import WmbenchError
from wmbench.learned.zoo import LEARNED_SCHEMA, ArchSpec

INPUT_WEIGHTS = ("W_ih", "W_dbc", "W_in")  # first axis = features


def param_shapes(arch: ArchSpec, F: int) -> dict[str, tuple[int, ...]]:
    """Tensor shapes of one model with F input features (see wmbench.learned.model)."""
    H, n = arch.hidden, arch.n_out
    if arch.arch == "gru":
        return {"W_ih": (F, 3 * H), "b_ih": (3 * H,), "W_rz": (H, 2 * H), "b_rz": (2 * H,),
                "W_n": (H, H), "b_n": (H,), "W_o": (H, n), "b_o": (n,)}
    return {"W_dbc": (F, 3 * H), "b_dbc": (3 * H,), "W_in": (F, H), "A_log": (H,),
            "W_o": (H, n), "b_o": (n,)}


def check_shapes(params: Mapping, arch: ArchSpec, F: int) -> str | None:
    """None if the tensors (numpy or torch) fit (arch, F); else a short reason."""
    want = param_shapes(arch, F)
    if set(params) != set(want):
        return f"tensors {sorted(params)} != expected {sorted(want)}"
    for n, s in want.items():
        shape = tuple(params[n].shape)
        if shape != s:
            if n in INPUT_WEIGHTS and shape[1:] == s[1:]:
                return f"feature width {shape[0]}, but the model needs {F}"
            return f"tensor {n} has shape {shape}, expected {s}"
        if not np.isfinite(np.asarray(params[n])).all():
            return f"tensor {n} has non-finite values"
    return None


def weights_sha256(params: Mapping[str, np.ndarray]) -> str:
    """Content hash of a model's tensors (order-independent, dtype- and shape-aware)."""
    h = hashlib.sha256()
    for n in sorted(params):
        a = np.ascontiguousarray(params[n])
        h.update(f"{n}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def params_table(params: Mapping[str, np.ndarray]) -> pa.Table:
    """The checkpoint table of a model's tensors (float32 values, as trained)."""
    names = list(params)
    return pa.table({
        "tensor": pa.array(names, pa.string()),
        "shape": pa.array([list(params[n].shape) for n in names], pa.list_(pa.int64())),
        "values": pa.array([np.asarray(params[n]).reshape(-1) for n in names],
                           pa.list_(pa.from_numpy_dtype(np.asarray(params[names[0]]).dtype))),
    })


def check_manifest(store, key: str, name: str = "") -> tuple[ArchSpec, dict]:
    """(arch, manifest) of a checkpoint, or WmbenchError if it does not describe this model."""
    what = f"checkpoint/{key}" + (f" ({name})" if name else "")
    man = store.manifest("checkpoint", key)
    cfg = man.get("config") or {}
    try:
        arch = ArchSpec(**cfg["arch"])
        want = arch.feature_names()
    except (KeyError, TypeError) as e:
        raise WmbenchError(f"{what}: manifest does not describe a model ({e}); "
                           "retrain with --force") from None
    if cfg.get("learned_schema") != LEARNED_SCHEMA:
        raise WmbenchError(f"{what} was written by learned schema {cfg.get('learned_schema')}, "
                           f"this wmbench reads {LEARNED_SCHEMA}; retrain with --force")
    if cfg.get("features") != want:
        raise WmbenchError(f"{what}: feature width {len(cfg.get('features') or [])} does not fit "
                           f"the model ({len(want)} features); retrain with --force")
    return arch, man


def read_params(store, key: str, name: str = "") -> dict[str, np.ndarray]:
    """A stored model's tensors as numpy arrays; WmbenchError if they do not fit."""
    what = f"checkpoint/{key}" + (f" ({name})" if name else "")
    arch, man = check_manifest(store, key, name)
    t = store.read("checkpoint", key)
    try:
        params = {}
        for n, s, v in zip(t.column("tensor").to_pylist(), t.column("shape").to_pylist(),
                           t.column("values").to_numpy(zero_copy_only=False), strict=True):
            arr = np.asarray(v)
            if int(np.prod(s)) != arr.size:
                raise ValueError(f"tensor {n}: {arr.size} values for shape {tuple(s)}")
            params[n] = arr.reshape(s).copy()
    except (KeyError, ValueError, pa.ArrowException) as e:
        raise WmbenchError(f"{what} is corrupted ({str(e).splitlines()[0][:120]}); "
                           "retrain with --force") from None
    why = check_shapes(params, arch, len(arch.feature_names()))
    if why is not None:
        raise WmbenchError(f"{what} does not fit the model: {why}; retrain with --force")
    if man.get("weights_sha256") not in (None, weights_sha256(params)):
        raise WmbenchError(f"{what}: tensors do not match the manifest's weights hash; "
                           "retrain with --force")
    return params
