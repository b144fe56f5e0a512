"""A learned observer's run never depends on the runs beside it, bit for bit.

The online step's GEMMs were once row-invariant only for output widths that fill the
kernel's column tiles: the 3-wide float64 readout gave a run other last bits when the
seeds chunked beside it moved it inside its 64-row block, so a unit's bytes depended on
how a study's level was split into tasks (the robust design's closed loop changed when
two training seeds were added). These tests pin the property at both levels.
"""

import hashlib

import numpy as np
import pytest
import torch

from wmbench import api
from wmbench.learned.model import as_stacked_single, init_params, residual_step
from wmbench.learned.zoo import ArchSpec

SIZES = (1, 2, 3, 5, 8, 13, 63, 64, 65, 100, 129)
OFFSETS = (0, 1, 5, 64, 70)


@pytest.mark.parametrize("plant", ["unicycle", "quadrotor2d"])  # readouts 3 and 7 wide
@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("arch", ["gru", "ssm"])
def test_online_step_is_row_invariant(arch, dtype, plant):
    spec = ArchSpec(arch=arch, anchor="ekf", plant=plant, readout_std=1.0)
    F = len(spec.feature_names())
    P = as_stacked_single(init_params(spec, F, 0, dtype=dtype))
    tdt = getattr(torch, dtype)
    rng = np.random.default_rng(0)
    N = 200
    x = torch.from_numpy(rng.normal(size=(1, N, F))).to(tdt)
    h = torch.from_numpy(rng.normal(size=(1, N, spec.hidden))).to(tdt)
    ref_h, ref_r = residual_step(arch, P, h, x)
    assert ref_r.shape == (1, N, spec.n_out)
    moved = []
    for n in SIZES:
        for off in OFFSETS:
            if off + n > N:
                continue
            hh, rr = residual_step(arch, P, h[:, off:off + n].clone(), x[:, off:off + n].clone())
            if not (torch.equal(hh, ref_h[:, off:off + n])
                    and torch.equal(rr, ref_r[:, off:off + n])):
                moved.append((n, off))
    assert not moved, f"rows whose bits changed with their batch (size, offset): {moved}"


def _digests(store, kind):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((store.root / kind).glob("*.parquet"))}


def test_closed_loop_of_learned_observers_is_byte_identical_in_chunks(trained_copy, tiny,
                                                                      tmp_path):
    """One batch vs the smallest memory budget's chunks (51 + 50 + 50 seeds: runs move
    to other places in their 64-row blocks): the same artifact bytes."""
    import shutil

    from wmbench.store import Store

    store, _, _ = trained_copy
    other = Store(tmp_path / "chunks")
    shutil.copytree(store.root, other.root)
    args = dict(observers="ssm_dr,gru_ekf", conds="compound", seeds=151)
    api.closedloop(**args, store=store)
    api.closedloop(**args, store=other, budget=16 << 20)
    one, chunks = _digests(store, "closedloop"), _digests(other, "closedloop")
    assert len(one) == 2 and one == chunks
