"""A minimal reader of binary PCD files (the reference clouds of decoder tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("I", 4): "<i4"}


def read_pcd(path: Path) -> np.ndarray:
    """The points of a ``DATA binary`` PCD as a structured array named by its FIELDS."""
    data = path.read_bytes()
    marker = b"DATA binary\n"
    start = data.index(marker) + len(marker)
    header = dict(line.split(" ", 1) for line in data[:start].decode("ascii").splitlines() if line and line[0] != "#")
    names = header["FIELDS"].split()
    sizes = [int(s) for s in header["SIZE"].split()]
    kinds = header["TYPE"].split()
    counts = [int(c) for c in header["COUNT"].split()]
    if any(c != 1 for c in counts):
        raise ValueError("fields with COUNT > 1 are not supported")
    dtype = np.dtype([(n, _TYPES[(k, s)]) for n, k, s in zip(names, kinds, sizes, strict=True)])
    n_points = int(header["POINTS"])
    return np.frombuffer(data, dtype=dtype, count=n_points, offset=start)


def xyz(points: np.ndarray) -> np.ndarray:
    """(N, 3) float64 coordinates of a structured point array."""
    return np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
