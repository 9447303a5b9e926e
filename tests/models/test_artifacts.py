"""The shared artifact helpers: a reproducible ``.npz`` writer."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from models.artifacts import sha256_of, write_npz


def _arrays(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {"weight_0": rng.normal(size=(4, 3)).astype(np.float32), "bias_0": rng.normal(size=4)}


def test_write_npz_round_trips_through_np_load(tmp_path: Path, rng: np.random.Generator):
    arrays = _arrays(rng)
    write_npz(tmp_path / "w.npz", arrays)
    with np.load(tmp_path / "w.npz") as loaded:
        assert sorted(loaded.files) == sorted(arrays)
        for name, array in arrays.items():
            np.testing.assert_array_equal(loaded[name], array)
            assert loaded[name].dtype == array.dtype


def test_the_same_arrays_give_the_same_bytes_at_another_time(tmp_path: Path, rng: np.random.Generator):
    arrays = _arrays(rng)
    write_npz(tmp_path / "a.npz", arrays)
    time.sleep(2.1)  # zip times have a 2 s resolution: a time stamp would differ now
    write_npz(tmp_path / "b.npz", dict(reversed(list(arrays.items()))))
    assert sha256_of(tmp_path / "a.npz") == sha256_of(tmp_path / "b.npz")
