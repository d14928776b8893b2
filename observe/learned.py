"""A learned segmenter (torch): camera frames -> per-pixel classes -> a canonical rendering in
the renderer's own flat colours, which the classic detector then reads as a clean frame (as
colour codes, `observe.detect.CodeDetector`; on two cores a forked helper process makes and
reads most batches' renderings).

The network tells figure from ground (object, ball marker, hand palm and fingers, pusher, bin
fill, background); an object pixel's colour is the palette hue of the box-filtered frame
there, which noise barely moves and lighting drift does not change.

Training data comes from the world: frames rendered with the chosen visuals and, for each, the
classes its instance mask and clean rendering give (object colour, ball marker, the hand's
palm and fingers, the pusher, bin fill; everything else, distractors and texture included, is
background). At run time the network sees pixels only.

The network works at a quarter of the resolution (a 4x4 patch stem, three 3x3 convolutions
with growing dilation) and predicts classes at half resolution (sub-pixel shuffle); the class
map is scaled up to full size for the detector. Weights files record the frame size they were
trained for and are checked on load.
"""

from __future__ import annotations

import itertools
import math
import mmap
import multiprocessing as mp
import os
import pickle
import signal
import traceback
from collections.abc import Iterator
from contextlib import closing, contextmanager
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from observe.background import HandSearch
from observe.detect import HUE_CLASS, CodeDetector, IncrementalDetector, detect_bins, is_noisy
from observe.records import BinObservation, FrameDetections, Tracks
from world.camera import CameraModel
from world.demonstrator import run_demonstration
from world.errors import ImitateError, SceneError
from world.fields import Rule, Rules, check_fields
from world.files import write_atomic
from world.generate import generate_scene
from world.render import HAND_EDGE_RGB, HAND_RGB, MARKER_RGB, SKY_RGB, pale
from world.spec import COLOURS, PALETTE_RGB, SceneSpec
from world.tasks import TASKS
from world.visuals import visuals_preset, with_visuals

CLASSES = ("background", "object", "marker", "palm", "finger", "pusher", "bin")
OBJECT, MARKER, PALM, FINGER, PUSHER, BIN = range(1, len(CLASSES))
NOT_OBJECT = [0, PALM, FINGER, PUSHER, BIN]  # background, then every class from PALM on
FORMAT = "imitate.segmenter"
VERSION = 1
DEFAULT_WEIGHTS = "segmenter.pt"
MIN_EPISODES = len(TASKS)
BATCH_FRAMES = 16  # fastest per frame on this CPU; fewer calls into torch per frame
READING_SAMPLES = 8  # frames that decide how an episode's codes are read (`Reading`)
HELPER_SLOTS = 4  # batches the helper process may have made before this one takes them
SLOT_BYTES = 4 << 20  # room for one batch's detections, pickled (about 0.2 MB)
# Torch's own threads: the network's 16-channel convolutions are too small to split across
# threads (a second costs more CPU than it saves); the second core runs a helper process
# beside the caller instead (`_shared_detection_batches`).
INFERENCE_THREADS = 1
HUE_BLUR_PX = 5  # box filter before reading an object pixel's hue: noise averages out
# The colour each class is painted with in the canonical rendering; object pixels take the
# palette colour of their hue, bins are background here (`bins_from_classes` paints them).
PAINT = np.array([SKY_RGB, SKY_RGB, MARKER_RGB, HAND_RGB, HAND_EDGE_RGB, (55, 55, 60),
                  SKY_RGB], np.uint8)
# Canonical codes: the classes, then one per palette colour (objects, by their hue).
CODE_RGB = np.zeros((256, 3), np.uint8)
CODE_RGB[: len(CLASSES)] = PAINT
CODE_RGB[len(CLASSES) : len(CLASSES) + len(COLOURS)] = [PALETTE_RGB[c] for c in COLOURS]
# Each class's code before objects are painted: objects and bins are background.
CLASS_CODE = np.zeros(256, np.uint8)
CLASS_CODE[: len(CLASSES)] = [0, 0, MARKER, PALM, FINGER, PUSHER, 0]


class WeightsError(ImitateError):
    """A weights file that is missing, unreadable, or made for other frames."""


@dataclass(frozen=True)
class TrainConfig:
    """Training: `episodes` demonstrations (tasks in turn, 2-6 items), every
    `frame_stride`-th frame of each; `steps` Adam steps on `batch` random crops of `crop_px`
    (half of them centred on a labelled pixel); `width` channels."""

    episodes: int = 24
    frame_stride: int = 10
    steps: int = 2000
    batch: int = 16
    crop_px: int = 128
    lr: float = 3e-3
    width: int = 16

    FIELDS: ClassVar[Rules] = {
        "episodes": Rule(1, 10_000, doc="demonstrations to learn from"),
        "frame_stride": Rule(1, doc="every n-th frame of a demonstration is taken"),
        "steps": Rule(1, 1_000_000, doc="Adam steps"),
        "batch": Rule(1, doc="crops per step"),
        "crop_px": Rule(16, unit="px", doc="side of a square training crop, a multiple of 4"),
        "lr": Rule(0.0, 1.0, open_lo=True, example="3e-3", doc="peak learning rate"),
        "width": Rule(1, doc="channels of the network"),
    }

    def validate(self) -> TrainConfig:
        check_fields(self)
        if self.episodes < MIN_EPISODES:
            raise ImitateError(
                f"{self.episodes} episode(s) are too few to train on: the segmenter must see "
                f"every task; give --episodes {MIN_EPISODES} or more (24 makes the default model)"
            )
        if self.crop_px % 4:
            raise ImitateError(f"TrainConfig.crop_px={self.crop_px!r} must be a multiple of 4 "
                               "(the network's stride); use e.g. 128")
        return self


class SegmenterNet(nn.Module):
    """(B, 3, H, W) floats in [-0.5, 0.5], H and W multiples of 4 -> (B, K, H/2, W/2) logits."""

    def __init__(self, width: int = 16, n_classes: int = len(CLASSES)):
        super().__init__()
        self.width = width
        self.stem = nn.Conv2d(3, width, 4, stride=4)
        self.body = nn.ModuleList(
            nn.Conv2d(width, width, 3, padding=d, dilation=d) for d in (1, 2, 4))
        self.head = nn.Conv2d(width, 4 * n_classes, 1)

    def init_weights(self, generator: torch.Generator) -> SegmenterNet:
        """Kaiming-uniform weights and zero biases, drawn from `generator`."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_uniform_(m.weight, a=math.sqrt(5), generator=generator)
                nn.init.zeros_(m.bias)
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = F.relu(self.stem(x))
        for conv in self.body:
            f = F.relu(f + conv(f))
        return F.pixel_shuffle(self.head(f), 2)


def class_map(render: np.ndarray, mask: np.ndarray, spec: SceneSpec) -> np.ndarray:
    """(H, W) uint8 training classes of one frame from its clean rendering and instance mask."""
    n = len(spec.objects)
    obj = (mask >= 1) & (mask <= n)
    out = np.where(obj, OBJECT, 0).astype(np.uint8)
    out[obj & (render == MARKER_RGB).all(axis=2)] = MARKER
    agent = mask == n + 1
    palm = (render == HAND_RGB).all(axis=2)
    finger = (render == HAND_EDGE_RGB).all(axis=2)
    out[agent] = PUSHER
    out[agent & palm] = PALM
    out[agent & finger] = FINGER
    for b in spec.bins:
        out[(mask == 0) & (render == pale(PALETTE_RGB[b.colour])).all(axis=2)] = BIN
    return out


@dataclass(frozen=True)
class TrainingSet:
    frames: np.ndarray  # (N, H, W, 3) uint8, camera effects applied
    classes: np.ndarray  # (N, H, W) uint8 indices into CLASSES
    scenes: tuple[str, ...]  # "task seed objects visuals" of each episode


def training_set(visuals: tuple[str, ...], config: TrainConfig, rng: np.random.Generator
                 ) -> TrainingSet:
    """Frames and classes from `config.episodes` scripted demonstrations, the visuals presets
    taken in turn, scene seeds drawn from `rng`."""
    for v in visuals:
        visuals_preset(v)
    frames, classes, scenes = [], [], []
    k = 0
    while len(scenes) < config.episodes:
        task, preset = TASKS[k % len(TASKS)], visuals[len(scenes) % len(visuals)]
        k += 1
        seed, n_objects = int(rng.integers(2**31)), int(rng.integers(2, 7))
        try:
            spec = with_visuals(generate_scene(task, seed, n_objects), preset)
        except SceneError:  # no layout for this seed
            continue
        kept: list[np.ndarray] = []
        episode = run_demonstration(spec, seed,
                                    on_render=_keeper(spec, config.frame_stride, kept))
        frames.append(episode.frames[:: config.frame_stride])
        classes.extend(kept)
        scenes.append(f"{task} {seed} {n_objects} {preset}")
    return TrainingSet(np.concatenate(frames), np.stack(classes), tuple(scenes))


def _keeper(spec: SceneSpec, stride: int, kept: list[np.ndarray]):
    """An `on_render` callback that keeps the classes of every `stride`-th frame."""
    count = itertools.count()

    def keep(render: np.ndarray, mask: np.ndarray) -> None:
        if next(count) % stride == 0:
            kept.append(class_map(render, mask, spec))

    return keep


def _to_input(frames: np.ndarray) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> (B, 3, H', W') floats in channels-last memory (oneDNN's fast
    layout), bottom and right edges repeated up to multiples of 4."""
    b, h, w, _ = frames.shape
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()
    x = x.mul_(1.0 / 255.0).sub_(0.5)
    pad_h, pad_w = -h % 4, -w % 4
    if pad_h or pad_w:
        x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
    return x.contiguous(memory_format=torch.channels_last)


DECOY_SATURATION = 120  # a background pixel this colourful (3x3 mean) is a distractor


def _decoys(frames: np.ndarray, classes: np.ndarray) -> list[torch.Tensor]:
    """Per frame, the (row, column) of background pixels as colourful as objects: the
    distractors, which crops are centred on as often as on the objects."""
    out = []
    for f, c in zip(frames, classes, strict=True):
        mean = cv2.blur(f, (3, 3)).astype(np.int16)
        colourful = (mean.max(axis=2) - mean.min(axis=2)) > DECOY_SATURATION
        out.append(torch.from_numpy(np.argwhere(colourful & (c == 0))))
    return out


def _crop_origin(pixels: torch.Tensor, h: int, w: int, c: int,
                 generator: torch.Generator) -> tuple[int, int]:
    """A c x c crop's top-left corner: around one of `pixels` (jittered by c/4), or anywhere
    when there are none."""
    if len(pixels) == 0:
        return (int(torch.randint(h - c + 1, (1,), generator=generator)),
                int(torch.randint(w - c + 1, (1,), generator=generator)))
    y, x = pixels[int(torch.randint(len(pixels), (1,), generator=generator))].tolist()
    dy, dx = torch.randint(-c // 4, c // 4 + 1, (2,), generator=generator).tolist()
    return min(max(y - c // 2 + dy, 0), h - c), min(max(x - c // 2 + dx, 0), w - c)


def train_segmenter(data: TrainingSet, config: TrainConfig, generator: torch.Generator,
                    progress=None) -> SegmenterNet:
    """Adam on cross-entropy at full resolution (each half-resolution prediction stands for
    its 2x2 pixels), crops and initial weights drawn from `generator`. A third of the crops
    centre on a labelled pixel, a third on a distractor, a third anywhere."""
    config.validate()
    net = SegmenterNet(config.width).init_weights(generator).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, config.lr, total_steps=config.steps)
    frames = torch.from_numpy(data.frames)
    labels = torch.from_numpy(data.classes).long()
    decoys = _decoys(data.frames, data.classes)
    nowhere = torch.zeros((0, 2), dtype=torch.long)
    n, h, w = labels.shape
    c = config.crop_px
    net.train()
    for step in range(config.steps):
        idx = torch.randint(n, (config.batch,), generator=generator)
        xs, ys = [], []
        for j, f in enumerate(idx.tolist()):
            around = (torch.nonzero(labels[f]), decoys[f], nowhere)[j % 3]
            y0, x0 = _crop_origin(around, h, w, c, generator)
            xs.append(frames[f, y0 : y0 + c, x0 : x0 + c])
            ys.append(labels[f, y0 : y0 + c, x0 : x0 + c])
        x = _to_input(torch.stack(xs).numpy())
        logits = net(x).repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)
        loss = F.cross_entropy(logits, torch.stack(ys))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if progress is not None:
            progress(step + 1, loss.item())
    return net.eval()


def save_weights(net: SegmenterNet, path: Path, width_px: int, height_px: int,
                 meta: dict) -> None:
    """Write the weights with their frame size and class list, atomically."""
    blob = {"format": FORMAT, "version": VERSION, "width_px": int(width_px),
            "height_px": int(height_px), "classes": list(CLASSES), "channels": net.width,
            "meta": meta, "state_dict": {k: v.detach().clone() for k, v in
                                         net.state_dict().items()}}
    write_atomic(path, lambda f: torch.save(blob, f), lambda tmp: load_weights(tmp, width_px,
                                                                            height_px))


def default_weights_path() -> Path:
    """The weights that ship with the package."""
    return Path(str(resources.files("observe") / "weights" / DEFAULT_WEIGHTS))


def load_weights(path: Path | None, width_px: int, height_px: int) -> SegmenterNet:
    """The network in a weights file (the shipped one when `path` is None), checked to be
    whole, of this format and for frames of `width_px` x `height_px`."""
    path = default_weights_path() if path is None else Path(path)
    fix = "train matching weights with `imitate train-perception` or drop --weights"
    if not path.is_file():
        raise WeightsError(f"weights file {str(path)!r} does not exist; {fix}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated, not a torch file, or holding arbitrary objects
        raise WeightsError(f"weights file {str(path)!r} is truncated or not a segmenter's "
                           f"weights ({type(exc).__name__}); {fix}") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise WeightsError(f"weights file {str(path)!r} is not a segmenter's weights; {fix}")
    if blob.get("version") != VERSION or tuple(blob.get("classes", ())) != CLASSES:
        raise WeightsError(f"weights file {str(path)!r} is version {blob.get('version')!r} "
                           f"with other classes; this build reads version {VERSION}; {fix}")
    size = (blob.get("width_px"), blob.get("height_px"))
    if size != (width_px, height_px):
        raise WeightsError(f"weights file {str(path)!r} is for {size[0]}x{size[1]} px frames, "
                           f"these are {width_px}x{height_px} px; {fix}")
    net = SegmenterNet(int(blob.get("channels", 0)))
    try:
        net.load_state_dict(blob["state_dict"])
    except (KeyError, RuntimeError, TypeError) as exc:
        raise WeightsError(f"weights file {str(path)!r} does not fit the segmenter "
                           f"({str(exc).splitlines()[0]}); {fix}") from None
    return net.eval().to(memory_format=torch.channels_last)


@dataclass(frozen=True)
class Classified:
    """The network's reading of T frames at half resolution: each pixel's most likely class,
    and two margins that are scaled up smoothly so outlines keep sub-pixel shape: object
    (object or marker over every other class) and marker (marker over object), in logits."""

    classes: np.ndarray  # (T, h, w) uint8 indices into CLASSES
    object_margin: np.ndarray  # (T, h, w) float32
    marker_margin: np.ndarray  # (T, h, w) float32


def inference_dtype() -> torch.dtype:
    """The number type the network runs in: bfloat16 where oneDNN has it on this CPU (AVX-512:
    the convolutions take two thirds of float32's time, and about 1 pixel's class in 10,000
    differs), else float32."""
    supported = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    return torch.bfloat16 if supported is not None and supported() else torch.float32


@dataclass(frozen=True)
class Inference:
    """The network's weights as inference uses them, in `dtype`: the stem's for raw 0-255
    pixels (the input scaling folded in, so frames go in with one uint8 conversion), each body
    convolution's with its dilation, and the head's."""

    dtype: torch.dtype
    stem: tuple[torch.Tensor, torch.Tensor]
    body: tuple[tuple[torch.Tensor, torch.Tensor, int], ...]
    head: tuple[torch.Tensor, torch.Tensor]


def inference(net: SegmenterNet, dtype: torch.dtype | None = None) -> Inference:
    """`net` prepared for inference in `dtype` (default `inference_dtype()`)."""
    dtype = inference_dtype() if dtype is None else dtype
    with torch.inference_mode():
        w, b = net.stem.weight, net.stem.bias
        return Inference(
            dtype, ((w / 255.0).contiguous().to(dtype), (b - 0.5 * w.sum(dim=(1, 2, 3))).to(dtype)),
            tuple((c.weight.to(dtype), c.bias.to(dtype), c.dilation[0]) for c in net.body),
            (net.head.weight.to(dtype), net.head.bias.to(dtype)))


def _quarter_logits(net: Inference, frames: np.ndarray) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> the head's output as (B, K, 2, 2, H/4, W/4) logits, contiguous
    class planes (sub-pixel (i, j) of quarter-resolution cell (y, x) is half-resolution pixel
    (2y + i, 2x + j)); bottom and right edges repeated up to multiples of 4. The 1x1 head is
    a batched matrix product straight into class planes: the same numbers as the convolution
    here, in half the time of its channels-last output made contiguous."""
    h, w = frames.shape[1:3]
    pad_h, pad_w = -h % 4, -w % 4
    if pad_h or pad_w:
        frames = np.pad(frames, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).to(net.dtype)
    f = F.conv2d(x, *net.stem, stride=4).relu_()
    for weight, bias, d in net.body:
        f = F.conv2d(f, weight, bias, padding=d, dilation=d).add_(f).relu_()
    b, c, qh, qw = f.shape
    pixels = f.permute(0, 2, 3, 1).reshape(b, qh * qw, c)  # a view of channels-last memory
    weight = net.head[0].reshape(1, -1, c).expand(b, -1, -1)
    out = torch.baddbmm(net.head[1].view(1, -1, 1), weight, pixels.transpose(1, 2))
    return out.view(b, len(CLASSES), 2, 2, qh, qw)


def classify(net: SegmenterNet, frames: np.ndarray, batch: int = BATCH_FRAMES) -> Classified:
    """(T, H, W, 3) uint8 frames -> classes and margins at (ceil(H/2), ceil(W/2)), in batches
    of `batch` frames. Torch runs on one thread here (`INFERENCE_THREADS`) and the caller's
    setting is restored."""
    threads = torch.get_num_threads()
    torch.set_num_threads(INFERENCE_THREADS)
    try:
        prepared = inference(net)
        parts = [_classify_batch(prepared, frames[a : a + batch])
                 for a in range(0, len(frames), batch)]
    finally:
        torch.set_num_threads(threads)
    return Classified(*(np.concatenate([getattr(p, k) for p in parts])
                        for k in ("classes", "object_margin", "marker_margin")))


def _classify_batch(net: Inference, frames: np.ndarray) -> Classified:
    """One batch's classes and margins; the reductions over the class planes run at quarter
    resolution, before the sub-pixel shuffle, in few calls into torch."""
    h, w = frames.shape[1:3]
    shape = ((h + 1) // 2, (w + 1) // 2)
    with torch.inference_mode():
        q = _quarter_logits(net, frames)
        o, m = q[:, OBJECT], q[:, MARKER]
        best = q.max(dim=1).indices.to(torch.uint8)  # the first of tied classes wins
        rest = torch.maximum(q[:, NOT_OBJECT[0]], q[:, PALM:].amax(dim=1))
        return Classified(_half(best, *shape),
                          _half((torch.maximum(o, m) - rest).float(), *shape),
                          _half((m - o).float(), *shape))


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells it)."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else os.cpu_count() or 1


def detect_learned(net: SegmenterNet, frames: np.ndarray, camera: CameraModel,
                   batch: int = BATCH_FRAMES
                   ) -> tuple[tuple[BinObservation, ...], tuple[FrameDetections, ...]]:
    """Bins and per-frame detections of (T, H, W, 3) frames through the segmenter
    (`learned_detections`, all of them)."""
    with learned_detections(net, frames, camera, batch) as (bins, stream):
        return bins, tuple(stream)


@contextmanager
def learned_detections(net: SegmenterNet, frames: np.ndarray, camera: CameraModel,
                       batch: int = BATCH_FRAMES
                       ) -> Iterator[tuple[tuple[BinObservation, ...],
                                           Iterator[FrameDetections]]]:
    """Bins and a stream of the per-frame detections of (T, H, W, 3) frames through the
    segmenter, the hand added by background subtraction where the network missed it
    (`HandSearch.stream`): batches of `batch` frames are classified, rendered as canonical
    codes and read (`_detection_batches`, here and, on two cores, in a helper process too),
    so that a consumer of the stream (the tracker) works while the helper makes later ones.
    Leaving the context stops the helper."""
    with closing(_detection_batches(net, frames, batch, _helper_possible())) as batches:
        first = next(batches)
        bins = bins_from_classes(first[1], frames[:15], camera)
        detections = (d for _, _, batch_detections in itertools.chain([first], batches)
                      for d in batch_detections)
        yield bins, HandSearch(frames).stream(detections)


def _helper_possible() -> bool:
    """Whether a helper process can share the work: two cores or more, and a process that
    may fork children (not a daemonic worker, and an OS that forks)."""
    return (usable_cores() >= 2 and not mp.current_process().daemon
            and "fork" in mp.get_all_start_methods())


def _batch_detections(net: Inference, frames: np.ndarray, reading: Reading
                      ) -> tuple[np.ndarray, tuple[FrameDetections, ...]]:
    """One batch's first classes (half resolution) and the detections in its frames' canonical
    codes, read by a reader of its own (`_code_reader`), so that a batch's detections depend
    on its frames and the episode's `reading` only, whichever process reads them."""
    seen = _classify_batch(net, frames)
    read = _code_reader(reading)
    return seen.classes[0], tuple(read(canonical_codes(seen, k, f))
                                  for k, f in enumerate(frames))


def _detection_batches(net: SegmenterNet, frames: np.ndarray, batch: int, helper: bool
                       ) -> Iterator[tuple[int, np.ndarray, tuple[FrameDetections, ...]]]:
    """(first frame, its classes, detections) of each batch of `batch` frames, in order, all
    read alike (`episode_reading`). With `helper` a forked process shares the batches
    (`_shared_detection_batches`); else all are made here. Torch runs on one thread either way
    (`INFERENCE_THREADS`; the caller's setting is restored). A batch's detections are the same
    whoever makes them, and so are the outputs."""
    threads = torch.get_num_threads()
    torch.set_num_threads(INFERENCE_THREADS)
    try:
        prepared = inference(net)
        reading = episode_reading(prepared, frames)
        starts = range(0, len(frames), batch)
        if not helper or len(starts) < 2:
            for a in starts:
                yield a, *_batch_detections(prepared, frames[a : a + batch], reading)
            return
        yield from _shared_detection_batches(prepared, frames, batch, reading)
    finally:
        torch.set_num_threads(threads)


def _shared_detection_batches(net: Inference, frames: np.ndarray, batch: int,
                              reading: Reading
                              ) -> Iterator[tuple[int, np.ndarray, tuple[FrameDetections, ...]]]:
    """`_detection_batches` with a forked helper process (see there). Each process claims the
    next batch to make from a counter they share (`_claim`), so that neither waits for the
    other but on the last one. The helper pickles its batches into slots of memory they share
    (a pipe would hold it up until this process reads) and says so over a pipe; this process
    takes them in whenever it looks for a batch and hands the slot back at once."""
    n = -(-len(frames) // batch)
    ctx = mp.get_context("fork")
    claimed = ctx.Value("q", 1)  # batch 0 is made here, first: the bins come from it
    shared = mmap.mmap(-1, HELPER_SLOTS * SLOT_BYTES)  # anonymous and shared with the child
    here, there = ctx.Pipe()
    helper = ctx.Process(target=_helper_main, daemon=True,
                         args=(net, frames, batch, n, reading, claimed, shared, there, here))
    helper.start()
    there.close()
    try:
        for slot in range(HELPER_SLOTS):
            _give(here, slot)
        ready = {0: _batch_detections(net, frames[:batch], reading)}
        for i in range(n):
            while i not in ready:
                if not here.poll() and (k := _claim(claimed, n)) is not None:
                    ready[k] = _batch_detections(net, frames[k * batch : (k + 1) * batch],
                                                 reading)
                    continue
                j, slot, message = _received(here)
                at = slot * SLOT_BYTES
                ready[j] = pickle.loads(shared[at : at + message] if isinstance(message, int)
                                        else message)
                _give(here, slot)
            yield i * batch, *ready.pop(i)
        _give(here, None)
        helper.join()
    finally:
        if helper.is_alive():
            helper.kill()
            helper.join()
        here.close()
        shared.close()


def _claim(claimed, n: int) -> int | None:
    """The next batch to make, counted in `claimed` (shared by the two processes), or None
    once all `n` are."""
    with claimed.get_lock():
        k = claimed.value
        if k >= n:
            return None
        claimed.value = k + 1
    return k


HELPER_DIED = ("the segmenter's helper process died before it finished (killed, or out of "
               "memory?); run again, or on one core (`taskset -c 0`)")


def _give(conn, slot: int | None) -> None:
    """Hand the helper a free slot (or None: stop)."""
    try:
        conn.send(slot)
    except OSError:
        raise RuntimeError(HELPER_DIED) from None


def _received(conn) -> tuple[int, int, int | bytes]:
    """The helper's next batch: (batch index, slot, the pickle's length in the slot or, should
    it not fit, the pickle itself); its failure raised here."""
    try:
        message = conn.recv()
    except (EOFError, OSError):
        raise RuntimeError(HELPER_DIED) from None
    if isinstance(message, str):
        raise RuntimeError(f"the segmenter's helper process failed:\n{message}")
    return message


def _helper_main(net: Inference, frames: np.ndarray, batch: int, n: int, reading: Reading,
                 claimed, shared: mmap.mmap, conn, parent_end) -> None:
    """The helper process: for each free slot it is handed, until None, the next of the `n`
    batches it claims, its first classes and detections pickled into the slot, then (index, slot,
    length) back (the pickle itself instead of its length should it not fit); a failure goes
    back as its traceback. It closes its copy of the parent's end of the pipe, so that it
    sees the end of input should the parent die, and leaves Ctrl-C to the parent (which stops
    it)."""
    parent_end.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        torch.set_num_threads(INFERENCE_THREADS)
        while (slot := conn.recv()) is not None:
            if (j := _claim(claimed, n)) is None:
                continue
            made = pickle.dumps(
                _batch_detections(net, frames[j * batch : (j + 1) * batch], reading),
                protocol=pickle.HIGHEST_PROTOCOL)
            if len(made) <= SLOT_BYTES:
                shared[slot * SLOT_BYTES : slot * SLOT_BYTES + len(made)] = made
                conn.send((j, slot, len(made)))
            else:
                conn.send((j, slot, made))
    except EOFError:  # the parent is gone
        pass
    except BaseException:
        conn.send(traceback.format_exc())


def _half(planes: torch.Tensor, h: int, w: int) -> np.ndarray:
    """(B, 2, 2, qh, qw) sub-pixel planes -> (B, h, w) half-resolution maps."""
    b, _, _, qh, qw = planes.shape
    return planes.permute(0, 3, 1, 4, 2).reshape(b, 2 * qh, 2 * qw)[:, :h, :w].numpy()


def _upscaled(half: np.ndarray, h: int, w: int, smooth: bool) -> np.ndarray:
    """A half-resolution map scaled to (h, w): bilinear for margins, nearest for classes."""
    how = cv2.INTER_LINEAR if smooth else cv2.INTER_NEAREST
    return cv2.resize(half, (2 * half.shape[1], 2 * half.shape[0]), interpolation=how)[:h, :w]


def _region_colours(obj: np.ndarray, hue: np.ndarray) -> np.ndarray:
    """The codes of the object pixels (`obj`'s true pixels in row-major order, whose OpenCV
    hues are `hue`): each connected object region in its majority palette colour, unless it
    holds items of several colours (`_colour_parts`). Noise and blur push an outline's hue
    into a neighbouring colour, which must not cut a fringe off as an object of its own."""
    n, labels = cv2.connectedComponents(obj.view(np.uint8), connectivity=8)
    region, colour = labels[obj], HUE_CLASS[hue]
    hist = np.bincount(region * len(COLOURS) + colour,
                       minlength=n * len(COLOURS)).reshape(n, len(COLOURS))
    first = len(CLASSES)
    out = (first + np.argmax(hist, axis=1)).astype(np.uint8)[region]
    several = np.flatnonzero((hist >= MIN_COLOUR_PART_PX).sum(axis=1) >= 2)
    if not len(several):
        return out
    image = np.zeros(obj.shape, np.uint8)
    image[obj] = colour
    codes = np.zeros(obj.shape, np.uint8)
    codes[obj] = out
    for r in several:
        inside = labels == r
        x, y, w, h = cv2.boundingRect(inside.view(np.uint8))
        box = (slice(y, y + h), slice(x, x + w))
        parts = _colour_parts(inside[box], image[box],
                              np.flatnonzero(hist[r] >= MIN_COLOUR_PART_PX))
        if parts is not None:
            codes[box][inside[box]] = first + parts
    return codes[obj]


MIN_COLOUR_PART_PX = 40  # an item's pixels of one colour in a region: under half the smallest's
COLOUR_CORE_KERNEL = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def _colour_parts(inside: np.ndarray, colour: np.ndarray, candidates: np.ndarray
                  ) -> np.ndarray | None:
    """The palette colour of each of a region's pixels (`inside`, row-major), when the region
    holds items of two or more colours: each candidate colour's pixels opened with a 5 px disc
    keep its items' cores (an outline's fringe of another hue is narrower and vanishes), and
    every pixel takes the colour of the nearest core; None when fewer than two cores remain."""
    cores = []
    for c in candidates:
        core = cv2.morphologyEx(((colour == c) & inside).view(np.uint8), cv2.MORPH_OPEN,
                                COLOUR_CORE_KERNEL)
        if cv2.countNonZero(core) >= MIN_COLOUR_PART_PX:
            cores.append((c, core))
    if len(cores) < 2:
        return None
    dist = np.stack([cv2.distanceTransform(1 - core, cv2.DIST_L2, 3) for _, core in cores])
    nearest = np.argmin(dist, axis=0)[inside]
    return np.array([c for c, _ in cores], np.uint8)[nearest]


def _one_agent(classes: np.ndarray) -> np.ndarray:
    """Classes with the agent (palm, finger, pusher) kept in its largest connected region
    only: stray agent pixels along an item's outline would make it look clipped by the
    hand."""
    agent = cv2.inRange(classes, PALM, PUSHER)
    n, labels = cv2.connectedComponents(agent, connectivity=8)  # 3x faster than with stats
    if n <= 2:
        return classes
    largest = 1 + int(np.argmax(np.bincount(labels.ravel(), minlength=n)[1:]))
    out = classes.copy()
    out[(labels != largest) & (agent != 0)] = 0
    return out


def canonical(seen: Classified, t: int, frame: np.ndarray) -> np.ndarray:
    """Frame t's reading -> the full-size canonical rendering (RGB) of `canonical_codes`."""
    return _code_rgb(canonical_codes(seen, t, frame))


def _code_rgb(code: np.ndarray) -> np.ndarray:
    """Codes (H, W) -> the RGB rendering they stand for."""
    return cv2.LUT(cv2.merge([code, code, code]), CODE_RGB.reshape(256, 1, 3))


def canonical_codes(seen: Classified, t: int, frame: np.ndarray) -> np.ndarray:
    """Frame t's reading -> the full-size canonical rendering as codes (indices into
    `CODE_RGB`): the agent's classes (its largest region), objects where the smooth object
    margin is positive (in the palette colour of the filtered hue), markers where the marker
    margin is too; object and bin classes are background here. Hues are read only in the box
    around the objects."""
    h, w = frame.shape[:2]
    code = _upscaled(cv2.LUT(_one_agent(seen.classes[t]), CLASS_CODE), h, w, smooth=False)
    obj = _upscaled(seen.object_margin[t], h, w, smooth=True) > 0
    if obj.any():
        x, y, bw, bh = cv2.boundingRect(obj.view(np.uint8))
        r = HUE_BLUR_PX // 2
        x0, y0, x1, y1 = max(x - r, 0), max(y - r, 0), min(x + bw + r, w), min(y + bh + r, h)
        hsv = cv2.cvtColor(cv2.blur(frame[y0:y1, x0:x1], (HUE_BLUR_PX, HUE_BLUR_PX)),
                           cv2.COLOR_RGB2HSV)
        box = (slice(y, y + bh), slice(x, x + bw))
        inner = (slice(y - y0, y - y0 + bh), slice(x - x0, x - x0 + bw))
        o = obj[box]
        painted = code[box]
        painted[o] = _region_colours(o, hsv[inner][..., 0][o])
        marker = o & (_upscaled(seen.marker_margin[t], h, w, smooth=True)[box] > 0)
        painted[marker] = MARKER
    return code


@dataclass(frozen=True)
class Reading:
    """How an episode's canonical codes are read, decided once for the whole episode so that
    every batch is read alike: as codes, or as RGB renderings should they look noisy to the
    detector (which would median-filter them); and the agent it looks for ('hand',
    'pusher', or None for either)."""

    noisy: bool
    agent_kind: str | None


def episode_reading(net: Inference, frames: np.ndarray) -> Reading:
    """The `Reading` of (T, H, W, 3) frames, from `READING_SAMPLES` of them spread over the
    episode: noisy if the first one's rendering looks so, the agent the one whose classes
    (palm and fingers, or pusher) cover more of them (neither if none shows)."""
    sample = np.unique(np.linspace(0, len(frames) - 1, READING_SAMPLES).round().astype(int))
    seen = _classify_batch(net, frames[sample])
    counts = np.bincount(seen.classes.ravel(), minlength=len(CLASSES))
    hand, pusher = int(counts[PALM] + counts[FINGER]), int(counts[PUSHER])
    kind = None if hand == pusher else "hand" if hand > pusher else "pusher"
    return Reading(is_noisy(canonical(seen, 0, frames[0])), kind)


def _code_reader(reading: Reading):
    """A function (codes of a frame) -> its detections. Renderings are clean, so the detector
    reads their codes directly (`CodeDetector`); should they look noisy to it, it reads the
    RGB renderings instead (`Reading`)."""
    detector = IncrementalDetector() if reading.noisy else CodeDetector(CODE_RGB)
    detector.agent_kind = reading.agent_kind
    if reading.noisy:
        return lambda code: detector.detect(_code_rgb(code))
    return detector.detect


STILL_PX = 3.0  # a track whose points all lie this close to their median never moved
ITEM_NOTCH_FRAC = 0.15  # balls and blocks have at most one notch this deep ...
ITEM_MIN_FILL = 0.6  # ... fill their minimum-area rectangle (a disc: 0.79) ...
ITEM_MAX_ASPECT = 1.5  # ... are about as long as wide ...
ITEM_MIN_FULL = 0.85  # ... and have no hole but a ball's marker (8% of it; a ring's is 31%)
DECOY_MARGIN_PX = 4
DECOY_MIN_SATURATION = 130  # an item's saturation (bins' pale fill stays below)
COLOURS_ARRAY = np.array(COLOURS)


def still_decoys(tracks: Tracks, frames: np.ndarray) -> list[bool]:
    """Per track, whether it is a static distractor: never in a bin (where items pile up and
    come to rest), it never moved
    (95% of its points within `STILL_PX` or half its size of their median), and the mean of
    the frames around it (noise averaged away over the whole episode) shows a shape no ball or
    block has in the track's colour (a ring, bar, cross or triangle: not convex, not filling
    its rectangle, elongated, or with a hole)."""
    out = []
    h, w = frames.shape[1:3]
    for k in range(tracks.n_tracks):
        seen = np.flatnonzero(tracks.visible[:, k])
        pts = tracks.xy_px[seen, k]
        if (len(pts) == 0 or (tracks.in_bin[seen, k] >= 0).any() or np.percentile(
                np.linalg.norm(pts - np.median(pts, axis=0), axis=1), 95)
                > max(STILL_PX, 0.5 * tracks.size_px[k])):
            out.append(False)
            continue
        cx, cy = np.median(pts, axis=0)
        r = int(tracks.size_px[k]) + DECOY_MARGIN_PX
        x0, y0 = max(int(cx) - r, 0), max(int(cy) - r, 0)
        x1, y1 = min(int(cx) + r + 1, w), min(int(cy) + r + 1, h)
        mean = frames[:, y0:y1, x0:x1].mean(axis=0).astype(np.uint8)
        hsv = cv2.cvtColor(mean, cv2.COLOR_RGB2HSV)
        mask = ((hsv[..., 1] >= DECOY_MIN_SATURATION)
                & (COLOURS_ARRAY[HUE_CLASS[hsv[..., 0]]] == tracks.colour[k])).astype(np.uint8)
        contours = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
        out.append(bool(contours) and not _item_like(max(contours, key=cv2.contourArea), mask))
    return out


def _item_like(contour: np.ndarray, mask: np.ndarray) -> bool:
    """Whether an outline is a ball's or a block's (`ITEM_*` bounds): at most one deep
    notch (a ball's marker on its rim; a cross has four), filling its minimum-area rectangle
    (a triangle fills half), about as long as wide (not a bar), without a hole (a ring)."""
    area = cv2.contourArea(contour)
    if area < 4 or len(contour) < 4:
        return True
    (_, _), (rw, rh), _ = cv2.minAreaRect(contour)
    hull = cv2.convexHull(contour, returnPoints=False)
    defects = cv2.convexityDefects(contour, np.sort(hull, axis=0))
    deep = 0 if defects is None else int(
        (defects.reshape(-1, 4)[:, 3] / 256.0 > ITEM_NOTCH_FRAC * max(rw, rh)).sum())
    filled = np.zeros_like(mask)
    cv2.drawContours(filled, [contour], -1, 1, -1)
    full = cv2.countNonZero(filled & mask) / max(cv2.countNonZero(filled), 1)
    return (deep <= 1 and area / max(rw * rh, 1e-9) >= ITEM_MIN_FILL
            and max(rw, rh) <= ITEM_MAX_ASPECT * max(min(rw, rh), 1e-9)
            and full >= ITEM_MIN_FULL)


def bins_from_classes(classes: np.ndarray, frames: np.ndarray, camera: CameraModel
                      ) -> tuple[BinObservation, ...]:
    """Bins from the first frame's classes: each connected bin region painted with the pale
    tint of the palette hue its pixels have on average over `frames`, then read as on a clean
    frame."""
    h, w = frames.shape[1:3]
    full = cv2.resize(classes, (2 * classes.shape[1], 2 * classes.shape[0]),
                      interpolation=cv2.INTER_NEAREST)[:h, :w]
    img = np.empty((h, w, 3), np.uint8)
    img[:] = SKY_RGB
    n, labels = cv2.connectedComponents((full == BIN).astype(np.uint8), connectivity=4)
    mean = frames.astype(np.float32).mean(axis=0)
    for k in range(1, n):
        region = labels == k
        rgb = mean[region].mean(axis=0).clip(0, 255).astype(np.uint8).reshape(1, 1, 3)
        hue = int(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[0, 0, 0])
        img[region] = pale(PALETTE_RGB[COLOURS[HUE_CLASS[hue]]])
    return detect_bins(img, camera)


def config_dict(config: TrainConfig, visuals: tuple[str, ...], seed: int) -> dict:
    """What made a weights file: the training config, visuals and seed."""
    return {**asdict(config), "visuals": list(visuals), "seed": int(seed)}
