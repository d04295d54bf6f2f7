"""Grid-block intensity signals (paper §III-C).

64 grid points are spread uniformly over the chest ROI (an 8×8 lattice of cell centres);
at each, a 20×20 pixel block is averaged in every frame, giving one sample of x_i(t).
The channel is green for RGB and mean intensity for thermal, low-light and NIR. Blocks
are shifted, never cut, to stay inside the frame; an ROI smaller than a block gives
overlapping blocks rather than an error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrmon.config import Modality
from rrmon.frames import Box, Channel, Frame


def channel_for(modality: Modality) -> Channel:
    """Green for RGB, mean intensity otherwise (paper §III-C)."""
    return "green" if modality == Modality.RGB else "gray"


@dataclass(frozen=True, slots=True)
class BlockGrid:
    """Block positions for one ROI as frame pixel indices, ready for one gather."""

    rows: np.ndarray  # (n_blocks, block, 1) row indices
    cols: np.ndarray  # (n_blocks, 1, block) column indices
    centres: np.ndarray  # (n_blocks, 2) x, y in frame pixels

    @property
    def size(self) -> int:
        return self.rows.shape[0]

    def boxes(self) -> list[Box]:
        """Each block as (x0, y0, x1, y1), for drawing."""
        return [
            (int(c[0, 0]), int(r[0, 0]), int(c[0, -1]) + 1, int(r[-1, 0]) + 1)
            for r, c in zip(self.rows, self.cols, strict=True)
        ]


def block_grid(roi: Box, shape: tuple[int, int], grid_size: int, block_px: int) -> BlockGrid:
    """The ``grid_size``² blocks of ``block_px`` pixels over ``roi`` in a frame of ``shape``."""
    h, w = shape
    b = max(1, min(block_px, h, w))
    x0, y0, x1, y1 = roi
    cx = x0 + (np.arange(grid_size) + 0.5) * (x1 - x0) / grid_size
    cy = y0 + (np.arange(grid_size) + 0.5) * (y1 - y0) / grid_size
    gx, gy = np.meshgrid(cx, cy)
    centres = np.stack([gx.ravel(), gy.ravel()], axis=1)
    left = np.clip(np.round(centres[:, 0] - b / 2).astype(int), 0, w - b)
    top = np.clip(np.round(centres[:, 1] - b / 2).astype(int), 0, h - b)
    offs = np.arange(b)
    rows = (top[:, None] + offs[None, :])[:, :, None]
    cols = (left[:, None] + offs[None, :])[:, None, :]
    return BlockGrid(rows=rows, cols=cols, centres=centres)


def sample_frame(frame: Frame, grid: BlockGrid, channel: Channel) -> np.ndarray:
    """One sample row of the block signals: each block's mean, one vectorised gather."""
    return frame.block_means(channel, grid.rows, grid.cols)
