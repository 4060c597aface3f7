"""Seeded stand-ins for MovingAI's large street and game maps (which are not shared here).

* :func:`street_map`: a city of rectangular blocks of buildings between streets of
  varying width, with courtyards and a few wider avenues, like the 1024² ``street``
  maps (Berlin, Boston, ...), which are rasterised building footprints.
* :func:`game_map`: caves from a smoothed random fill (cellular automaton), like the
  irregular rooms and corridors of the ``dao`` / ``bg`` game maps.

Both are reproducible from (size, seed); start and goal are free cells of the largest
free component nearest to opposite corners, so every query is long and solvable.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

__all__ = ["endpoints", "game_map", "street_map"]


def street_map(size: int, seed: int = 0) -> NDArray[np.bool_]:
    """Blocks of buildings between streets (True = blocked)."""
    rng = np.random.default_rng(seed)
    grid = np.zeros((size, size), dtype=bool)
    y = int(rng.integers(2, 8))
    while y < size:
        bh = int(rng.integers(20, 60))
        x = int(rng.integers(2, 8))
        while x < size:
            bw = int(rng.integers(20, 60))
            # a block: a few buildings, some touching, with a courtyard between them
            for _ in range(int(rng.integers(2, 7))):
                hx, hy = int(rng.integers(0, max(1, bw - 6))), int(rng.integers(0, max(1, bh - 6)))
                w, h = int(rng.integers(6, max(7, bw - hx + 1))), int(rng.integers(6, max(7, bh - hy + 1)))
                grid[y + hy : min(y + hy + h, y + bh), x + hx : min(x + hx + w, x + bw)] = True
            x += bw + int(rng.choice([3, 4, 5, 6, 12]))
        y += bh + int(rng.choice([3, 4, 5, 6, 12]))
    return grid


def game_map(size: int, seed: int = 0, fill: float = 0.45, steps: int = 5) -> NDArray[np.bool_]:
    """Caves: random fill smoothed by the 4-5 rule, at a coarse scale and upsampled x2."""
    rng = np.random.default_rng(seed)
    n = size // 2
    cells = rng.random((n, n)) < fill
    kernel = np.ones((3, 3), dtype=np.int64)
    for _ in range(steps):
        walls = ndimage.convolve(cells.astype(np.int64), kernel, mode="constant", cval=1)
        cells = walls >= 5
    grid = np.kron(cells, np.ones((2, 2), dtype=bool))[:size, :size]
    return np.ascontiguousarray(grid)


def endpoints(grid: NDArray[np.bool_], clearance: float = 0.0) -> tuple[tuple[int, int], tuple[int, int]]:
    """Cell centres free at ``clearance``, in the largest free component, nearest to opposite corners.

    A centre is free at clearance d when no blocked cell and no map edge lies within
    Chebyshev distance d + ½ of it; those centres' 4-connected components approximate
    the free space's (every query is then checked by the planners' own pre-check).
    """
    h, w = grid.shape
    r = int(np.ceil(clearance + 0.5 - 1e-9)) if clearance > 0 else 0
    ok = ~grid
    if r > 0:
        ok = ~ndimage.binary_dilation(grid, structure=np.ones((3, 3), bool), iterations=r - 1 if clearance + 0.5 <= r - 0.5 else r)
        ok[: r, :] = ok[-r:, :] = False
        ok[:, : r] = ok[:, -r:] = False
        ok &= ~grid
    labels, n = ndimage.label(ok)
    if n == 0:
        raise ValueError("no free cell")
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    ys, xs = np.nonzero(labels == int(np.argmax(sizes)))
    s = int(np.argmin(xs + ys))
    g = int(np.argmin((w - 1 - xs) + (h - 1 - ys)))
    return (int(xs[s]), int(ys[s])), (int(xs[g]), int(ys[g]))
