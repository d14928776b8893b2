"""Visual difficulty of a scene: the `clean`, `noisy` and `hard` presets and the per-episode
scenery a `VisualsConfig` draws (a textured floor and background, static distractor shapes in
the objects' colours, slow brightness and contrast drift).

Scenery is drawn into the static background and the drift scales whole frames, so instance
masks and every truth label stay what the physics made them: a distractor is background (mask
id 0). The one preset part that changes a scene's content is its look-alike pair (two items of
the same colour and shape), made by `with_visuals` where the layout has none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, ClassVar

import cv2
import numpy as np

from world.errors import SceneError
from world.fields import Rule, Rules, check_fields

if TYPE_CHECKING:
    from world.spec import ObjectSpec, SceneSpec

VISUALS = ("clean", "noisy", "hard")
MAX_DRIFT_FRACTION = 0.5
MAX_TEXTURE_CONTRAST = 80.0
MAX_DISTRACTORS = 20
DRIFT_PERIOD_S = (6.0, 16.0)  # a drift cycle is at least this slow (uniform draw per episode)
DISTRACTOR_SIZE_M = (0.10, 0.18)
DISTRACTOR_SHAPES = ("triangle", "ring", "bar", "cross")


@dataclass(frozen=True)
class VisualsConfig:
    """Scenery beyond the camera's own noise and blur (`CameraConfig`).

    `drift_fraction`: brightness and contrast each drift by up to this fraction (per episode a
    random level, varying slowly within it). `texture_contrast`: peak grey levels of the
    floor and background texture. `distractors`: static shapes in the objects' colours.
    `look_alikes`: the scene must hold two items of the same colour and shape."""

    drift_fraction: float = 0.0
    texture_contrast: float = 0.0
    distractors: int = 0
    look_alikes: bool = False

    @property
    def decorated(self) -> bool:
        """Draws scenery (texture or distractors) into the background."""
        return self.texture_contrast > 0 or self.distractors > 0

    FIELDS: ClassVar[Rules] = {
        "drift_fraction": Rule(0.0, MAX_DRIFT_FRACTION, example="0.3",
                               doc="brightness and contrast each drift by up to this fraction"),
        "texture_contrast": Rule(0.0, MAX_TEXTURE_CONTRAST, "grey levels", example="40",
                                 doc="peak contrast of the floor and background texture"),
        "distractors": Rule(0, MAX_DISTRACTORS, example="6",
                            doc="static shapes in the objects' colours"),
        "look_alikes": Rule(doc="the scene holds two items of the same colour and shape"),
    }

    def validate(self, objects: tuple[ObjectSpec, ...]) -> None:
        check_fields(self, where="visuals")
        if self.look_alikes and look_alike_pair(objects) is None:
            raise SceneError(
                "visuals.look_alikes is true but no two objects share colour and shape; give "
                "two objects the same colour and shape, or set look_alikes = false"
            )


@dataclass(frozen=True)
class VisualsPreset:
    """A named difficulty: camera noise and blur plus the scenery."""

    name: str
    noise_sigma: float
    blur_sigma_px: float
    visuals: VisualsConfig


PRESETS = {
    "clean": VisualsPreset("clean", 0.0, 0.0, VisualsConfig()),
    "noisy": VisualsPreset("noisy", 12.0, 1.0, VisualsConfig(drift_fraction=0.1)),
    "hard": VisualsPreset("hard", 24.0, 1.5, VisualsConfig(
        drift_fraction=0.3, texture_contrast=40.0, distractors=6, look_alikes=True)),
}


def visuals_preset(name: str) -> VisualsPreset:
    """The preset called `name` (one of `VISUALS`)."""
    if name not in PRESETS:
        raise SceneError(f"visuals preset {name!r} is unknown; choose one of {', '.join(VISUALS)}")
    return PRESETS[name]


def look_alike_pair(objects: tuple[ObjectSpec, ...]) -> tuple[int, int] | None:
    """The first two objects (indices) of the same colour and shape, or None."""
    for i, a in enumerate(objects):
        for j in range(i + 1, len(objects)):
            if (a.colour, a.shape) == (objects[j].colour, objects[j].shape):
                return i, j
    return None


def _as_ball(o: ObjectSpec) -> ObjectSpec:
    """A block turned into a ball of the same size (its bound shrinks, so nothing overlaps)."""
    name = "ball_" + o.name.split("_", 1)[1] if o.name.startswith("block_") else o.name
    return replace(o, shape="ball", name=name)


def look_alike_objects(spec: SceneSpec) -> tuple[ObjectSpec, ...]:
    """The scene's objects with two of the same colour and shape, changed as little as can be.
    Recolouring keeps the physics, so it comes first, except in `sort`, where colour is the
    goal: there a same-colour pair's block becomes a ball first."""
    objects = list(spec.objects)
    if len(objects) < 2:
        raise SceneError("a look-alike pair needs at least 2 objects; use --objects 2 or more")
    if look_alike_pair(spec.objects) is not None:
        return spec.objects
    pairs = [(i, j) for i in range(len(objects)) for j in range(i + 1, len(objects))]
    same_shape = [(i, j) for i, j in pairs if objects[i].shape == objects[j].shape]
    same_colour = [(i, j) for i, j in pairs if objects[i].colour == objects[j].colour]
    if (spec.task != "sort" and same_shape) or not same_colour:
        i, j = same_shape[0] if same_shape else pairs[0]
        objects[j] = replace(objects[j], colour=objects[i].colour)
    else:
        i, j = same_colour[0]
    if objects[i].shape != objects[j].shape:
        k = i if objects[i].shape == "block" else j
        objects[k] = _as_ball(objects[k])
    return tuple(objects)


def with_visuals(spec: SceneSpec, name: str) -> SceneSpec:
    """The scene at the difficulty of preset `name`: camera noise and blur, the scenery, and a
    look-alike pair where the preset wants one."""
    preset = visuals_preset(name)
    objects = look_alike_objects(spec) if preset.visuals.look_alikes else spec.objects
    camera = replace(spec.camera, noise_sigma=preset.noise_sigma,
                     blur_sigma_px=preset.blur_sigma_px)
    return replace(spec, objects=objects, camera=camera, visuals=preset.visuals).validate()


def with_picture(spec: SceneSpec, visuals: str | None, noise_sigma: float | None,
                 impulse_fraction: float | None) -> SceneSpec:
    """The scene with the command line's picture settings: a visuals preset, then Gaussian and
    impulse camera noise over it (None leaves a setting as the scene has it)."""
    if visuals is not None:
        spec = with_visuals(spec, visuals)
    if noise_sigma is not None:
        spec = spec.with_camera(noise_sigma=noise_sigma)
    if impulse_fraction is not None:
        spec = spec.with_camera(impulse_fraction=impulse_fraction)
    return spec


@dataclass(frozen=True)
class Drift:
    """Brightness gain and contrast factor over time: 1 + a * sin(2 pi t / period + phase)."""

    brightness_amp: float = 0.0
    brightness_period_s: float = 1.0
    brightness_phase: float = 0.0
    contrast_amp: float = 0.0
    contrast_period_s: float = 1.0
    contrast_phase: float = 0.0

    @classmethod
    def draw(cls, visuals: VisualsConfig, rng: np.random.Generator) -> Drift:
        """This episode's drift: each amplitude uniform in [0.5, 1] x `drift_fraction`."""
        if visuals.drift_fraction == 0:
            return cls()
        d = visuals.drift_fraction
        amp = rng.uniform(0.5, 1.0, size=2) * d
        period = rng.uniform(*DRIFT_PERIOD_S, size=2)
        phase = rng.uniform(0.0, 2.0 * math.pi, size=2)
        return cls(float(amp[0]), float(period[0]), float(phase[0]),
                   float(amp[1]), float(period[1]), float(phase[1]))

    def at(self, time_s: float) -> tuple[float, float]:
        """(brightness gain, contrast factor) at `time_s`."""
        b = 1.0 + self.brightness_amp * math.sin(
            2.0 * math.pi * time_s / self.brightness_period_s + self.brightness_phase)
        c = 1.0 + self.contrast_amp * math.sin(
            2.0 * math.pi * time_s / self.contrast_period_s + self.contrast_phase)
        return b, c


def texture(height_px: int, width_px: int, contrast: float,
            rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) float32 texture in [-contrast, contrast]: blotches at three scales plus fine
    grain, nearly grey (each channel's weight in [0.8, 1.2])."""
    acc = np.zeros((height_px, width_px), np.float32)
    for cells, weight in ((6, 0.5), (20, 0.3), (60, 0.2)):
        small = rng.uniform(-1.0, 1.0, size=(max(2, cells * height_px // width_px), cells))
        acc += weight * cv2.resize(small.astype(np.float32), (width_px, height_px),
                                   interpolation=cv2.INTER_CUBIC)
    acc /= max(float(np.abs(acc).max()), 1e-6)
    tint = rng.uniform(0.8, 1.2, size=3).astype(np.float32)
    return (contrast * acc)[..., None] * tint


def _distractor_points(shape: str, cx: float, cy: float, size: float, angle: float
                       ) -> list[np.ndarray]:
    """Outline polygons (pixels) of one distractor; a ring is its outer and inner circle."""
    if shape == "ring":
        t = np.linspace(0, 2 * math.pi, 32, endpoint=False)
        outer = np.stack([cx + 0.5 * size * np.cos(t), cy + 0.5 * size * np.sin(t)], 1)
        inner = np.stack([cx + 0.28 * size * np.cos(t), cy + 0.28 * size * np.sin(t)], 1)
        return [outer, inner]
    if shape == "triangle":
        local = [(0.0, -0.55), (0.5, 0.4), (-0.5, 0.4)]
    elif shape == "bar":
        local = [(-0.6, -0.15), (0.6, -0.15), (0.6, 0.15), (-0.6, 0.15)]
    else:  # cross: this bar and another across it
        local = [(-0.55, -0.12), (0.55, -0.12), (0.55, 0.12), (-0.55, 0.12)]
    ca, sa = math.cos(angle), math.sin(angle)
    pts = np.array([[cx + size * (x * ca - y * sa), cy + size * (x * sa + y * ca)]
                    for x, y in local])
    if shape == "cross":
        return [pts, _distractor_points("bar", cx, cy, size * 0.92, angle + 0.5 * math.pi)[0]]
    return [pts]


def draw_distractors(background: np.ndarray, spec: SceneSpec, px_per_m: float,
                     floor_v_px: float, rng: np.random.Generator) -> None:
    """Draw `spec.visuals.distractors` static shapes into `background` (RGB, in place), in the
    objects' colours, clear of the bins, the objects' starting places and each other."""
    from world.spec import PALETTE_RGB

    h, w = background.shape[:2]
    colours = sorted({o.colour for o in spec.objects})
    keep_out = [((b.left_m - 0.08) * px_per_m, (b.right_m + 0.08) * px_per_m)
                for b in spec.bins]
    taken = [(o.x_m * px_per_m, (spec.arena.height_m - o.y_m) * px_per_m,
              o.bound_radius_m * px_per_m) for o in spec.objects]
    placed = 0
    for _ in range(50 * spec.visuals.distractors):
        if placed == spec.visuals.distractors:
            break
        size = float(rng.uniform(*DISTRACTOR_SIZE_M)) * px_per_m
        r = 0.65 * size
        cx = float(rng.uniform(r + 2, w - r - 2))
        cy = float(rng.uniform(r + 2, h - r - 2))
        shape = DISTRACTOR_SHAPES[int(rng.integers(len(DISTRACTOR_SHAPES)))]
        colour = colours[int(rng.integers(len(colours)))]
        angle = float(rng.uniform(0, math.pi))
        straddles_floor = cy - r - 3 < floor_v_px < cy + r + 3
        over_pit = any(a - r < cx < b + r for a, b in keep_out) and cy + r > floor_v_px - 3
        crowded = any(math.hypot(cx - x, cy - y) < r + q + 4 for x, y, q in taken)
        if straddles_floor or over_pit or crowded:
            continue
        taken.append((cx, cy, r))
        polys = _distractor_points(shape, cx, cy, size, angle)
        fill = PALETTE_RGB[colour]
        if shape == "ring":
            ring = np.zeros((h, w), np.uint8)
            cv2.fillPoly(ring, [np.rint(polys[0]).astype(np.int32)], 1, cv2.LINE_8)
            cv2.fillPoly(ring, [np.rint(polys[1]).astype(np.int32)], 0, cv2.LINE_8)
            background[ring > 0] = fill
        else:
            for p in polys:
                cv2.fillConvexPoly(background, np.rint(p).astype(np.int32), fill, cv2.LINE_8)
        placed += 1
