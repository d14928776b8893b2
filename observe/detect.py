"""Detection from pixels only: objects, the agent and the bins, by HSV colour segmentation.

Objects are fully saturated palette colours (value ~230); bins are pale tints (low saturation)
rimmed with dark shades (low value), so one saturation/value box keeps objects only. The hand
and the pusher are unsaturated greys at values no static surface has. Per object: colour from
the hue, shape from the fill of its minimum-area rectangle and the white marker, centre from
the moments of the filled outline (marker included), a ball's angle from its marker, a block's
from the fourth-order complex moment (a square's outline is only known modulo pi/2).
Same-colour objects that touch form one blob; it is split at the peaks of its distance
transform (each peak a seed, pixels to the nearest seed less its radius).

`IncrementalDetector` re-detects only where a frame differs from the previous one, which gives
exactly the full-frame result at a fraction of the cost when few things move.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy import ndimage

from observe.records import AGENT, BinObservation, Blob, Detection, FrameDetections
from world.camera import CameraModel
from world.errors import ImitateError
from world.spec import COLOURS

OBJ_LO = np.array([0, 130, 140], np.uint8)  # saturated and bright: objects only
OBJ_HI = np.array([180, 255, 255], np.uint8)
HAND_LO = np.array([0, 0, 105], np.uint8)  # palm (175) and fingers (120), unsaturated
HAND_HI = np.array([180, 45, 200], np.uint8)
PALM_LO = np.array([0, 0, 150], np.uint8)
PUSHER_LO = np.array([0, 0, 0], np.uint8)  # body (55, 55, 60) and wheels (20)
PUSHER_HI = np.array([180, 70, 70], np.uint8)
WHITE_LO = np.array([0, 0, 246], np.uint8)  # a ball's marker: not the object's outline
WHITE_HI = np.array([180, 40, 255], np.uint8)
NOISY_WHITE_LO = np.array([0, 0, 244], np.uint8)  # blur blends the marker into the object
NOISY_WHITE_HI = np.array([180, 130, 255], np.uint8)
PALE_LO = np.array([0, 35, 200], np.uint8)  # bin fill: pale tint of a palette colour
PALE_HI = np.array([180, 110, 255], np.uint8)
MIN_OBJECT_AREA_PX = 8
MIN_NOISY_OBJECT_AREA_PX = 25  # a 3x3 opening leaves specks of 9 px and more
MIN_AGENT_AREA_PX = 60
ROI_MARGIN_PX = 2
# OpenCV hue 0..179: red 0, yellow 30, green 60, cyan 90, blue 120, magenta 150.
HUE_CLASS = ((np.arange(256) + 15) // 30 % 6).astype(np.intp)
SINGLE_MAX_ASPECT = 1.25
SINGLE_MIN_FILL = 0.70
BLOCK_MIN_SQUARENESS = 0.008
SPLIT_MIN_PEAK_RATIO = 0.45
SPLIT_ITERATIONS = 6
NOISY_SIGMA = 2.0
IMPULSE_LEVEL = 96  # grey levels by which a dead or hot pixel stands out from its 3x3 median
NOISY_IMPULSE_FRACTION = 0.0005  # clean renderings stay below 0.00015
OPEN_KERNEL = np.ones((3, 3), np.uint8)
NOISY_AGENT_MARGIN_PX = 3  # the opened agent mask loses its blurred rim


def _rgb(rgb: np.ndarray) -> np.ndarray:
    if not (isinstance(rgb, np.ndarray) and rgb.ndim == 3 and rgb.shape[2] == 3
            and rgb.dtype == np.uint8):
        raise ImitateError(
            f"a frame must be an (H, W, 3) uint8 RGB array, got "
            f"{getattr(rgb, 'shape', None)} {getattr(rgb, 'dtype', type(rgb).__name__)}"
        )
    return rgb


def _wrap_quarter(angle_rad: float) -> float:
    """An angle modulo pi/2, in [-pi/4, pi/4)."""
    q = 0.5 * math.pi
    return (angle_rad + 0.25 * math.pi) % q - 0.25 * math.pi


def _measure(filled: np.ndarray, obj: np.ndarray, x0: int, y0: int, colour: str,
             partial: bool, shape: str | None = None, blob: Blob | None = None,
             edge_px: np.ndarray | None = None) -> Detection:
    """One object from its filled mask (marker included) and its object-pixel mask (ROI at
    x0, y0); see `_measure_pixels`."""
    ys, xs = np.nonzero(filled)
    return _measure_pixels(xs, ys, obj[filled > 0] == 0, x0, y0, colour, partial, shape, blob,
                           edge_px)


def _fourth_moment(dx: np.ndarray, dy: np.ndarray) -> complex:
    """sum((dx + i dy)^4), squared twice in place (the numbers of `((z * z) ** 2).sum()`
    without its temporaries)."""
    z = np.empty(len(dx), np.complex128)
    z.real, z.imag = dx, dy
    np.multiply(z, z, out=z)
    return complex(np.multiply(z, z, out=z).sum())


def _measure_pixels(xs: np.ndarray, ys: np.ndarray, marker: np.ndarray, x0: int, y0: int,
                    colour: str, partial: bool, shape: str | None = None,
                    blob: Blob | None = None, edge_px: np.ndarray | None = None) -> Detection:
    """One object from its pixels (ROI columns and rows at x0, y0, in row-major order, marker
    included) and which of them are marker; `shape` when known, else classified; `blob` and
    `edge_px` are passed on. Centres are the pixels' means (their sums are whole numbers, so
    exact). A block's angle and its squareness come from the complex moment
    sum((z - c)^4), whose argument turns four times as fast as the square."""
    area = float(len(xs))
    cx, cy = int(xs.sum()) / area, int(ys.sum()) / area
    n_marker = int(np.count_nonzero(marker))
    c40 = _fourth_moment(xs - cx, ys - cy)
    squareness = abs(c40) / area**3  # 1/60 for a square, 0 for a disc
    marker_xy = None
    if shape is None:
        shape = "ball" if n_marker >= 2 or squareness < BLOCK_MIN_SQUARENESS else "block"
    if shape == "ball":
        size = 2.0 * math.sqrt(area / math.pi)
        if n_marker >= 2:
            mx, my = int(xs[marker].sum()) / n_marker, int(ys[marker].sum()) / n_marker
            angle = math.atan2(-(my - cy), mx - cx)
            marker_xy = (mx + x0, my + y0)
        else:
            angle = math.nan
    else:
        size = math.sqrt(area)
        angle = math.nan if partial else _wrap_quarter(
            -(math.atan2(c40.imag, c40.real) - math.pi) / 4.0
        )
    bx, by = int(xs.min()), int(ys[0])
    bbox = (bx + x0, by + y0, int(xs.max()) - bx + 1, int(ys[-1]) - by + 1)
    return Detection(colour, shape, (cx + x0, cy + y0), angle, size, area, bbox, partial,
                     marker_xy, edge_px, blob)


def _distances(filled: np.ndarray) -> np.ndarray:
    """Each pixel's Euclidean distance to the nearest zero pixel of the region, float32, as
    scipy's exact transform gives it. OpenCV's precise transform is four times faster, but its
    float32 results differ in the last bits from call to call (which would move tied peaks and
    break "same frames, same detections"): each is snapped to the root of a whole number, as
    every such distance is. A region without a zero pixel goes to scipy."""
    if cv2.countNonZero(filled) == filled.size:
        return ndimage.distance_transform_edt(filled > 0).astype(np.float32)
    d = cv2.distanceTransform(filled, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    return np.sqrt(np.rint(d * d)).astype(np.float32)


def _split(filled: np.ndarray, obj: np.ndarray, x0: int, y0: int, colour: str,
           partial: bool, blob: Blob | None = None) -> list[Detection]:
    """Split a blob of touching same-colour objects at its distance-transform peaks; each
    part keeps `blob`."""
    dt = _distances(filled)
    work = dt.copy()
    yy, xx = np.arange(dt.shape[0])[:, None], np.arange(dt.shape[1])[None, :]
    seeds: list[tuple[float, float, float]] = []
    first = float(dt.max())
    while True:
        _, peak, _, (px, py) = cv2.minMaxLoc(work)
        if peak < max(2.0, SPLIT_MIN_PEAK_RATIO * first):
            break
        seeds.append((float(px), float(py), float(peak)))
        work[(xx - px) ** 2 + (yy - py) ** 2 <= (1.42 * peak + 0.5) ** 2] = 0
    ys, xs = np.nonzero(filled)
    marker = obj[ys, xs] == 0
    if len(seeds) < 2:
        return [_measure_pixels(xs, ys, marker, x0, y0, colour, partial, blob=blob)]
    s = np.array(seeds)
    cost = np.hypot(xs[:, None] - s[None, :, 0], ys[:, None] - s[None, :, 1]) - s[None, :, 2]
    owner = np.argmin(cost, axis=1)
    out = []
    for k in range(len(seeds)):
        sel = owner == k
        out.append(_measure_pixels(xs[sel], ys[sel], marker[sel], x0, y0, colour, partial,
                                   blob=blob))
    return out


@dataclass(frozen=True)
class ShapeSeed:
    """What a tracker expects of one object in a blob: shape, size (ball diameter or block
    side), predicted centre and world angle (NaN when unknown)."""

    shape: str
    size_px: float
    xy_px: tuple[float, float]
    angle_rad: float


def split_blob(blob: Blob, seeds: Sequence[ShapeSeed]) -> list[Detection]:
    """Cut a blob into one detection per seed (that keeps some pixels) by alternating: give
    each pixel to the shape it lies deepest inside (signed distance to a disc, or Chebyshev
    distance to a square, less its half size), then move each shape to its part's centroid
    (and turn a square to its part's angle). Shapes do not overlap, so the true poses are a
    fixed point: a pixel inside one shape is outside every other."""
    ys, xs = np.nonzero(blob.mask)
    x, y = xs.astype(np.float64), ys.astype(np.float64)
    cx = np.array([s.xy_px[0] - blob.x0 for s in seeds])
    cy = np.array([s.xy_px[1] - blob.y0 for s in seeds])
    half = np.array([0.5 * s.size_px for s in seeds])
    phi = np.array([0.0 if not math.isfinite(s.angle_rad) else -s.angle_rad for s in seeds])
    block = np.array([s.shape == "block" for s in seeds])
    owner = np.zeros(len(x), np.intp)
    sd = np.empty((len(x), len(seeds)))
    for _ in range(SPLIT_ITERATIONS):
        for k in range(len(seeds)):  # each shape's own distance only
            dx, dy = x - cx[k], y - cy[k]
            if block[k]:
                c, s_ = math.cos(phi[k]), math.sin(phi[k])
                np.maximum(np.abs(dx * c + dy * s_), np.abs(dy * c - dx * s_), out=sd[:, k])
            else:
                np.hypot(dx, dy, out=sd[:, k])
            sd[:, k] -= half[k]
        new_owner = np.argmin(sd, axis=1)
        if np.array_equal(new_owner, owner):
            break
        owner = new_owner
        for k in range(len(seeds)):
            sel = owner == k
            n = np.count_nonzero(sel)
            if n < MIN_OBJECT_AREA_PX:
                continue
            xk, yk = x[sel], y[sel]
            cx[k], cy[k] = xk.sum() / n, yk.sum() / n  # `mean`'s numbers, without its overhead
            if block[k]:
                c40 = _fourth_moment(xk - cx[k], yk - cy[k])
                phi[k] = (math.atan2(c40.imag, c40.real) - math.pi) / 4.0
    marker = blob.obj_mask[ys, xs] == 0
    out = []
    for k, seed in enumerate(seeds):
        sel = owner == k
        if np.count_nonzero(sel) < MIN_OBJECT_AREA_PX:
            continue
        edge = None
        if blob.edge_ok is not None:
            part = np.zeros_like(blob.mask)
            part[ys[sel], xs[sel]] = 255
            contour = max(cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0],
                          key=len)
            edge = _edge(contour, blob.edge_ok, blob, cv2.subtract(blob.mask, part))
        out.append(_measure_pixels(xs[sel], ys[sel], marker[sel], blob.x0, blob.y0,
                                   blob.colour, blob.partial, seed.shape, blob, edge))
    return out


def _edge(contour: np.ndarray, edge_ok: np.ndarray, blob: Blob,
          other: np.ndarray | None = None) -> np.ndarray:
    """(N, 2) full-frame outline points (contour in the blob's region) that are the object's
    own edge: where `edge_ok` holds and, when given, not next to `other` (a touching part)."""
    pts = contour.reshape(-1, 2)
    keep = edge_ok[pts[:, 1], pts[:, 0]]
    if other is not None:
        keep &= cv2.dilate(other, np.ones((3, 3), np.uint8))[pts[:, 1], pts[:, 0]] == 0
    return (pts[keep] + (blob.x0, blob.y0)).astype(np.float64)


def _merge_fragments(dets: list[Detection]) -> list[Detection]:
    """Pieces of one object cut apart by the agent's fingers become one partial detection:
    same colour, both partial, bounding boxes at most 3 px apart."""
    parts = [d for d in dets if d.partial]
    if len(parts) < 2:
        return dets
    whole = [d for d in dets if not d.partial]
    merged: list[Detection] = []
    for d in parts:
        for i, m in enumerate(merged):
            (ax, ay, aw, ah), (bx, by, bw, bh) = m.bbox_xywh_px, d.bbox_xywh_px
            gap = max(bx - (ax + aw), ax - (bx + bw), by - (ay + ah), ay - (by + bh))
            if m.colour == d.colour and gap <= 3:
                area = m.area_px + d.area_px
                xy = tuple((np.array(m.xy_px) * m.area_px + np.array(d.xy_px) * d.area_px)
                           / area)
                x0, y0 = min(ax, bx), min(ay, by)
                x1, y1 = max(ax + aw, bx + bw), max(ay + ah, by + bh)
                big = m if m.area_px >= d.area_px else d
                merged[i] = replace(
                    big, xy_px=xy, area_px=area, bbox_xywh_px=(x0, y0, x1 - x0, y1 - y0),
                    edge_px=np.concatenate([m.edge_px, d.edge_px]),
                    marker_xy_px=m.marker_xy_px or d.marker_xy_px,
                )
                break
        else:
            merged.append(d)
    return whole + merged


def _is_single(contour: np.ndarray, area: float) -> bool:
    (_, _), (rw, rh), _ = cv2.minAreaRect(contour)
    a, b = rw + 1.0, rh + 1.0
    return max(a, b) <= SINGLE_MAX_ASPECT * min(a, b) and area >= SINGLE_MIN_FILL * a * b


def denoise(rgb: np.ndarray) -> np.ndarray:
    """A noisy frame made fit for fixed colour thresholds."""
    return cv2.medianBlur(rgb, 3)


def noise_sigma(rgb: np.ndarray) -> float:
    """Pixel noise of a frame (grey levels), from the median absolute response of the green
    channel to a Laplacian-difference kernel that cancels flat and linear intensity (Immerkaer
    1996; the median ignores edges). 0 for a clean rendering."""
    g = rgb[..., 1].astype(np.float32)
    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = cv2.filter2D(g, -1, k)[1:-1, 1:-1]
    return float(np.median(np.abs(r))) / (0.6745 * 6.0)


def impulse_fraction(rgb: np.ndarray) -> float:
    """Fraction of dead and hot pixels in a frame: pure black or white pixels that stand out
    from their 3x3 median by more than `IMPULSE_LEVEL` in some channel. Near 0 for a clean
    rendering (the white ball markers are wider than one pixel)."""
    stand_out = cv2.absdiff(rgb, cv2.medianBlur(rgb, 3)).max(axis=2) > IMPULSE_LEVEL
    extreme = (rgb.min(axis=2) == 255) | (rgb.max(axis=2) == 0)
    return float(np.count_nonzero(stand_out & extreme)) / stand_out.size


def is_noisy(rgb: np.ndarray) -> bool:
    """The camera adds Gaussian or impulse noise: such frames are median-filtered."""
    return noise_sigma(rgb) > NOISY_SIGMA or impulse_fraction(rgb) > NOISY_IMPULSE_FRACTION


class Detector:
    """Per-frame detection. The agent kind ('hand', 'pusher') is fixed at the first frame that
    shows one; until then both are looked for. Whether frames are noisy is decided on the
    first frame: noisy frames are median-filtered before segmentation. Frames with impulse
    noise alone (dead and hot pixels) are median-filtered too, which removes the impulses and
    leaves sharp edges, so they are then segmented like clean frames."""

    def __init__(self) -> None:
        self.agent_kind: str | None = None
        self.noisy: bool | None = None
        self.impulses: bool | None = None

    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        """The frame to segment: itself, or median-filtered when the camera is noisy."""
        if self.noisy is None:
            self.noisy = noise_sigma(rgb) > NOISY_SIGMA
            self.impulses = impulse_fraction(rgb) > NOISY_IMPULSE_FRACTION
        return denoise(rgb) if self.noisy or self.impulses else rgb

    def check(self, rgb: np.ndarray) -> np.ndarray:
        """The frame, checked to be one this detector reads."""
        return _rgb(rgb)

    def colours(self, rgb: np.ndarray) -> np.ndarray:
        """The image the thresholds read: HSV."""
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)

    def box(self, hsv: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Pixels within an HSV box (255), as is."""
        return cv2.inRange(hsv, lo, hi)

    def hue(self, hsv: np.ndarray) -> np.ndarray:
        """The OpenCV hue (0..179) of each pixel."""
        return hsv[..., 0]

    def in_range(self, hsv: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Pixels within an HSV box; on noisy frames opened with a 3x3 square, which removes
        specks and the 1-2 px lines of in-between colours that the camera's blur leaves along
        every edge (floor and sky, a bin's rim and fill)."""
        mask = self.box(hsv, lo, hi)
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, OPEN_KERNEL) if self.noisy else mask

    def detect(self, rgb: np.ndarray) -> FrameDetections:
        hsv = self.colours(self.prepare(self.check(rgb)))
        agent, agent_mask = self._agent(hsv, (0, 0))
        return FrameDetections(tuple(self.objects_in(hsv, (0, 0), agent_mask)), agent)

    def objects_in(self, hsv: np.ndarray, offset: tuple[int, int],
                   agent_mask: np.ndarray | None) -> list[Detection]:
        """Objects in an HSV image (or a region of one at `offset`, in full-frame pixels).
        `agent_mask` (same size) marks agent pixels, so clipped objects get `partial`."""
        ox, oy = offset
        min_area = MIN_NOISY_OBJECT_AREA_PX if self.noisy else MIN_OBJECT_AREA_PX
        obj = self.in_range(hsv, OBJ_LO, OBJ_HI)
        white = self.in_range(hsv, *((NOISY_WHITE_LO, NOISY_WHITE_HI) if self.noisy
                                     else (WHITE_LO, WHITE_HI)))
        fg = cv2.bitwise_or(obj, white)  # a marker on a ball's rim must not notch its outline
        contours, _ = cv2.findContours(fg, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        near_agent = None
        out: list[Detection] = []
        for c in contours:
            x, y, w, h = cv2.boundingRect(c)
            if w * h < min_area:
                continue
            local = c - (x, y)
            filled = np.zeros((h, w), np.uint8)
            cv2.drawContours(filled, [local], -1, 255, -1)
            sub = cv2.bitwise_and(obj[y : y + h, x : x + w], filled)
            if cv2.countNonZero(sub) < min_area:
                continue
            partial = False
            if agent_mask is not None:
                m = NOISY_AGENT_MARGIN_PX if self.noisy else 1
                near = agent_mask[max(0, y - m) : y + h + m, max(0, x - m) : x + w + m]
                partial = cv2.countNonZero(near) > 0
                if partial and near_agent is None:
                    hidden = cv2.bitwise_or(agent_mask, white)
                    near_agent = cv2.dilate(hidden, np.ones((3, 3), np.uint8))
            hue = self.hue(hsv[y : y + h, x : x + w][sub > 0])
            counts = np.bincount(HUE_CLASS[hue], minlength=6)
            order = np.argsort(counts)[::-1]
            pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray, str]] = []
            if counts[order[1]] > max(4, 0.05 * counts[order[0]]):
                classes = HUE_CLASS[self.hue(hsv[y : y + h, x : x + w])]
                for k in order:
                    if counts[k] < min_area:
                        break
                    part = np.where((classes == k) & (sub > 0), 255, 0).astype(np.uint8)
                    for pc in cv2.findContours(part, cv2.RETR_EXTERNAL,
                                               cv2.CHAIN_APPROX_NONE)[0]:
                        pf = np.zeros_like(part)
                        cv2.drawContours(pf, [pc], -1, 255, -1)
                        if cv2.countNonZero(pf) >= min_area:
                            pieces.append((pf, cv2.bitwise_and(pf, sub), pc, COLOURS[k]))
            else:
                pieces.append((filled, sub, local, COLOURS[order[0]]))
            if partial:
                edge_ok = near_agent[y : y + h, x : x + w] == 0
                edge_ok[:, :1] &= x > 0
                edge_ok[:1] &= y > 0
                edge_ok[:, -1:] &= x + w < obj.shape[1]
                edge_ok[-1:] &= y + h < obj.shape[0]
            for pf, ps, pc, colour in pieces:
                mask = cv2.bitwise_and(pf, fg[y : y + h, x : x + w])
                blob = Blob(colour, mask, ps, x + ox, y + oy, pc + (x + ox, y + oy),
                            float(cv2.countNonZero(mask)), edge_ok if partial else None)
                if not partial:
                    out.extend(self._one_or_many(pf, ps, x + ox, y + oy, colour, pc, blob))
                    continue
                out.append(_measure(pf, ps, x + ox, y + oy, colour, True, blob=blob,
                                    edge_px=_edge(pc, edge_ok, blob)))
        return _merge_fragments(out)

    def _one_or_many(self, filled, sub, x0, y0, colour, contour, blob) -> list[Detection]:
        if _is_single(contour, cv2.countNonZero(filled)):
            return [_measure(filled, sub, x0, y0, colour, False, blob=blob)]
        return _split(filled, sub, x0, y0, colour, False, blob)

    def _agent(self, hsv: np.ndarray, offset: tuple[int, int]
               ) -> tuple[Detection | None, np.ndarray | None]:
        """The largest hand- or pusher-coloured blob, its centre (the palm's for the hand), and
        the mask of agent pixels (on noisy frames only that blob's)."""
        best: tuple[float, str, np.ndarray, np.ndarray] | None = None
        kinds = (self.agent_kind,) if self.agent_kind else ("hand", "pusher")
        masks = {}
        for kind in kinds:
            lo, hi = (HAND_LO, HAND_HI) if kind == "hand" else (PUSHER_LO, PUSHER_HI)
            mask = self.in_range(hsv, lo, hi)
            masks[kind] = mask
            for c in cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]:
                a = cv2.contourArea(c)
                if a >= MIN_AGENT_AREA_PX and (best is None or a > best[0]):
                    best = (a, kind, c, mask)
        if best is None:
            mask = masks[kinds[0]] if len(kinds) == 1 and not self.noisy else None
            return None, mask
        _, kind, c, mask = best
        self.agent_kind = kind
        x, y, w, h = cv2.boundingRect(c)
        if self.noisy:  # elsewhere agent-coloured pixels are blurred edges, not the agent
            blob = np.zeros_like(mask)
            cv2.drawContours(blob, [c], -1, 255, -1, offset=(0, 0))
            mask = cv2.bitwise_and(mask, blob)
        roi = hsv[y : y + h, x : x + w]
        core = self.box(roi, PALM_LO, HAND_HI) if kind == "hand" else mask[y : y + h, x : x + w]
        m = cv2.moments(core, True)
        if m["m00"] == 0:
            m = cv2.moments(mask[y : y + h, x : x + w], True)
        ox, oy = offset
        xy = (m["m10"] / m["m00"] + x + ox, m["m01"] / m["m00"] + y + oy)
        det = Detection(kind, AGENT, xy, math.nan, float(max(w, h)), float(m["m00"]),
                        (x + ox, y + oy, w, h), False)
        return det, mask


def detect_frame(rgb: np.ndarray, camera: CameraModel | None = None,
                 bins: tuple[BinObservation, ...] = ()) -> FrameDetections:
    """Objects and the agent in one RGB frame (pixels only; camera and bins are not needed to
    find them and are accepted for a uniform stage signature)."""
    return Detector().detect(rgb)


def detect_bins(rgb: np.ndarray, camera: CameraModel) -> tuple[BinObservation, ...]:
    """Bins in a frame (the first one): pale-tinted pits, left to right. The floor surface is
    the top row of the pale fill; the interior spans the pale columns."""
    rgb = _rgb(rgb)
    if is_noisy(rgb):
        rgb = denoise(rgb)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    pale = cv2.inRange(hsv, PALE_LO, PALE_HI)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(pale, connectivity=4)
    found = []
    for k in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[k])
        if area < 100 or w < 5 or h < 5:
            continue
        hue = hsv[..., 0][labels == k]
        colour = COLOURS[int(np.argmax(np.bincount(HUE_CLASS[hue], minlength=6)))]
        left_px, right_px = float(x), float(x + w - 1)
        top_px, bottom_px = float(y) - 0.5, float(y + h - 1)
        left_m = float(camera.to_m(np.array([left_px - 0.5, 0.0]))[0])
        right_m = float(camera.to_m(np.array([right_px + 0.5, 0.0]))[0])
        floor_y_m = float(camera.to_m(np.array([0.0, top_px]))[1])
        bottom_y_m = float(camera.to_m(np.array([0.0, bottom_px + 0.5]))[1])
        found.append(BinObservation(colour, left_px, right_px, top_px, bottom_px, left_m,
                                    right_m, floor_y_m, bottom_y_m))
    return tuple(sorted(found, key=lambda b: b.left_px))


class IncrementalDetector(Detector):
    """Full-frame detection that only re-examines the part of a frame that changed.

    The changed pixels' bounding box (with a 2 px margin) is grown by every previous
    detection it overlaps, plus the margin, to a fixed point, so an object either lies wholly
    inside the re-examined region or wholly outside it, unchanged; the result equals
    `Detector.detect`'s. Noisy frames change everywhere: they are always seen whole.
    """

    def __init__(self, full_frac: float = 0.5) -> None:
        super().__init__()
        self.full_frac = full_frac
        self.prev: np.ndarray | None = None
        self.last: FrameDetections | None = None

    def detect(self, rgb: np.ndarray) -> FrameDetections:
        rgb = self.check(rgb)
        prev, last = self.prev, self.last
        self.prev = rgb
        if (prev is None or last is None or prev.shape != rgb.shape or self.noisy
                or self.impulses):
            self.last = super().detect(rgb)
            return self.last
        h, w = rgb.shape[:2]
        channels = rgb.shape[2] if rgb.ndim == 3 else 1
        diff = cv2.absdiff(rgb.reshape(h, -1), prev.reshape(h, -1))
        x, y, bw, bh = cv2.boundingRect(diff)
        if bw == 0:
            return last
        m = ROI_MARGIN_PX
        x0, x1 = x // channels - m, (x + bw - 1) // channels + 1 + m
        y0, y1 = y - m, y + bh + m
        boxes = [d.bbox_xywh_px for d in last.objects]
        if last.agent is not None:
            boxes.append(last.agent.bbox_xywh_px)
        inside = [False] * len(boxes)
        grown = True
        while grown:
            grown = False
            for i, (bx, by, bw_, bh_) in enumerate(boxes):
                if not inside[i] and bx < x1 and bx + bw_ > x0 and by < y1 and by + bh_ > y0:
                    inside[i] = grown = True
                    x0, y0 = min(x0, bx - m), min(y0, by - m)
                    x1, y1 = max(x1, bx + bw_ + m), max(y1, by + bh_ + m)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if (x1 - x0) * (y1 - y0) > self.full_frac * w * h:
            self.last = super().detect(rgb)
            return self.last
        hsv = self.colours(rgb[y0:y1, x0:x1])
        keep_agent = last.agent is not None and not inside[-1]
        if keep_agent:
            agent = last.agent
            lo, hi = (HAND_LO, HAND_HI) if self.agent_kind == "hand" else (PUSHER_LO, PUSHER_HI)
            mask = self.in_range(hsv, lo, hi)
        else:
            agent, mask = self._agent(hsv, (x0, y0))
        kept = [d for d, ins in zip(last.objects, inside, strict=False) if not ins]
        found = self.objects_in(hsv, (x0, y0), mask)
        self.last = FrameDetections(tuple(kept + found), agent)
        return self.last


class CodeDetector(IncrementalDetector):
    """`IncrementalDetector` on frames of colour codes, (H, W) uint8 indices into `code_rgb`
    (256 flat RGB colours), instead of RGB frames: each HSV box becomes a 256-entry table
    over the codes, so the detections are those of the RGB frames the codes stand for, without
    converting a frame to colours and back. The frames they stand for must be clean (no
    median filter): `is_noisy` false on the first."""

    def __init__(self, code_rgb: np.ndarray, full_frac: float = 0.5) -> None:
        super().__init__(full_frac)
        self.noisy = self.impulses = False
        self.code_hsv = cv2.cvtColor(code_rgb.reshape(256, 1, 3), cv2.COLOR_RGB2HSV)
        self.code_hue = np.ascontiguousarray(self.code_hsv[:, 0, 0])
        self.tables: dict[bytes, np.ndarray] = {}

    def check(self, codes: np.ndarray) -> np.ndarray:
        if not (isinstance(codes, np.ndarray) and codes.ndim == 2 and codes.dtype == np.uint8):
            raise ImitateError(
                f"a code frame must be an (H, W) uint8 array, got "
                f"{getattr(codes, 'shape', None)} {getattr(codes, 'dtype', type(codes).__name__)}"
            )
        return codes

    def prepare(self, codes: np.ndarray) -> np.ndarray:
        return codes

    def colours(self, codes: np.ndarray) -> np.ndarray:
        return codes

    def box(self, codes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        key = lo.tobytes() + hi.tobytes()
        table = self.tables.get(key)
        if table is None:
            table = self.tables[key] = cv2.inRange(self.code_hsv, lo, hi).reshape(256)
        return cv2.LUT(codes, table)

    def hue(self, codes: np.ndarray) -> np.ndarray:
        return self.code_hue[codes]
