"""Camera model: converts between world metres (y up) and image pixels (v down).

Pixel centres sit at integer coordinates (OpenCV's convention): pixel (u, v) covers
[u - 0.5, u + 0.5) x [v - 0.5, v + 0.5). World x = 0 is the left edge of pixel column 0 and
world y = arena height is the top edge of row 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    width_px: int
    height_px: int
    px_per_m: float
    origin_x_m: float = 0.0
    top_y_m: float = 2.5

    @classmethod
    def for_arena(cls, width_m: float, height_m: float, width_px: int, height_px: int):
        return cls(width_px, height_px, width_px / width_m, 0.0, height_m)

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """World points (..., 2) in metres to pixel coordinates (..., 2) as (u, v)."""
        xy_m = np.asarray(xy_m, dtype=np.float64)
        u = (xy_m[..., 0] - self.origin_x_m) * self.px_per_m - 0.5
        v = (self.top_y_m - xy_m[..., 1]) * self.px_per_m - 0.5
        return np.stack([u, v], axis=-1)

    def to_m(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) as (u, v) to world points (..., 2) in metres."""
        uv_px = np.asarray(uv_px, dtype=np.float64)
        x = (uv_px[..., 0] + 0.5) / self.px_per_m + self.origin_x_m
        y = self.top_y_m - (uv_px[..., 1] + 0.5) / self.px_per_m
        return np.stack([x, y], axis=-1)

    def length_px(self, length_m: float) -> float:
        return length_m * self.px_per_m

    def length_m(self, length_px: float) -> float:
        return length_px / self.px_per_m

    def angle_to_image(self, angle_rad: float) -> float:
        """World angles are counter-clockwise with y up; in the image (v down) they flip sign."""
        return -angle_rad
