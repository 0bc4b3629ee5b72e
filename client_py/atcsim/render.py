"""Pictures of a sector with numpy alone (no plotting library): the ``rgb_array`` render mode."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

# Distinct colours for the aircraft, cycled (matplotlib's tab10).
_PALETTE = np.array([(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
                     (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127),
                     (188, 189, 34), (23, 190, 207)], dtype=np.uint8)
_RED = np.array((220, 0, 0), dtype=np.uint8)


def exit_on_border(x: float, y: float, heading_deg: float, side: float):
    """Where the ray from (x, y) along the heading meets the square's border: the exit point,
    since every aircraft starts heading straight at its exit."""
    dx, dy = math.sin(math.radians(heading_deg)), math.cos(math.radians(heading_deg))
    ts = []
    for edge, d, p in ((0.0, dx, x), (side, dx, x), (0.0, dy, y), (side, dy, y)):
        if abs(d) > 1e-12:
            t = (edge - p) / d
            if t > 0:
                ts.append(t)
    t = min(ts)
    return x + t * dx, y + t * dy


class _Canvas:
    """An RGB image whose coordinates are NM, north up, with a margin around the sector."""

    def __init__(self, side_nm: float, size_px: int, margin_nm: float = 6.0):
        self.image = np.full((size_px, size_px, 3), 255, dtype=np.uint8)
        self.scale = size_px / (side_nm + 2 * margin_nm)
        self.margin = margin_nm

    def to_px(self, x: float, y: float):
        n = self.image.shape[0]
        return (self.margin + x) * self.scale, n - 1 - (self.margin + y) * self.scale

    def line(self, p0, p1, color) -> None:
        (x0, y0), (x1, y1) = self.to_px(*p0), self.to_px(*p1)
        n = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
        xs = np.rint(np.linspace(x0, x1, n)).astype(int)
        ys = np.rint(np.linspace(y0, y1, n)).astype(int)
        size = self.image.shape[0]
        keep = (xs >= 0) & (xs < size) & (ys >= 0) & (ys < size)
        self.image[ys[keep], xs[keep]] = color

    def disc(self, x: float, y: float, radius_px: float, color, ring: float = 0.0) -> None:
        """A filled disc, or with ring > 0 a circle of that width."""
        cx, cy = self.to_px(x, y)
        size = self.image.shape[0]
        x0, x1 = max(int(cx - radius_px - 1), 0), min(int(cx + radius_px + 2), size)
        y0, y1 = max(int(cy - radius_px - 1), 0), min(int(cy + radius_px + 2), size)
        if x0 >= x1 or y0 >= y1:
            return
        yy, xx = np.ogrid[y0:y1, x0:x1]
        d = np.sqrt((xx - cx) ** 2 + (yy - cy) ** 2)
        mask = np.abs(d - radius_px) <= ring / 2 if ring > 0 else d <= radius_px
        self.image[y0:y1, x0:x1][mask] = color


def sector_image(tracks: Sequence[np.ndarray], side_nm: float, separation_nm: float = 5.0,
                 size_px: int = 512) -> np.ndarray:
    """The sector [size_px, size_px, 3] (uint8) after the states ``tracks`` (each [A, 4]: x NM,
    y NM, heading deg, present), first to last: each aircraft's track in its colour, a cross at
    its exit, a dot where it is now, and a red ring around each present aircraft closer than
    ``separation_nm`` to another."""
    canvas = _Canvas(side_nm, size_px)
    corners = [(0, 0), (side_nm, 0), (side_nm, side_nm), (0, side_nm), (0, 0)]
    for a, b in zip(corners[:-1], corners[1:]):
        canvas.line(a, b, (0, 0, 0))
    first, now = tracks[0], tracks[-1]
    for i in range(first.shape[0]):
        color = _PALETTE[i % len(_PALETTE)]
        ex, ey = exit_on_border(first[i, 0], first[i, 1], first[i, 2], side_nm)
        arm = 1.5
        canvas.line((ex - arm, ey - arm), (ex + arm, ey + arm), color)
        canvas.line((ex - arm, ey + arm), (ex + arm, ey - arm), color)
        for prev, cur in zip(tracks[:-1], tracks[1:]):
            if prev[i, 3] > 0:
                canvas.line(prev[i, :2], cur[i, :2], color)
        if now[i, 3] > 0:
            canvas.disc(now[i, 0], now[i, 1], 3.5, color)
    live = np.flatnonzero(now[:, 3] > 0)
    xy = now[live, :2]
    close = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) < separation_nm
    np.fill_diagonal(close, False)
    for k in np.flatnonzero(close.any(1)):
        canvas.disc(xy[k, 0], xy[k, 1], separation_nm / 2 * canvas.scale, _RED, ring=2.0)
    return canvas.image
