"""Camera frames as H.264 video for recordings (`rr.VideoStream`), encoded and decoded with PyAV
(libx264 / FFmpeg's h264 decoder).

A noisy camera's frames are incompressible as PNG (~110-160 kB each at sigma 8); as H.264 they
cost ~10 kB. The encoder keeps the camera's grain (`tune=grain`: x264 otherwise smooths the
noise away with the fine detail perception reads, such as a ball's rotation marker), has no
B-frames (Rerun's VideoStream needs decode order = frame order) and one thread, so the same
frames give the same bytes on every machine. Its look-ahead delays packets by a few frames, so
each packet comes with the index of the frame it encodes. PyAV is imported inside these
functions: it is needed only where video is asked for.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

import numpy as np
import rerun as rr

from world.errors import ImitateError

DEFAULT_CRF = 23  # libx264 constant rate factor: 0 lossless .. 51 worst; 23 is its default
TUNE = "grain"
PRESET = "veryfast"
KEYFRAME_INTERVAL = 60  # frames between IDR frames, so a viewer can seek without decoding far


def _av():
    try:
        import av
    except ImportError:
        raise ImitateError("video needs PyAV, which is not installed; install it with "
                           "pip install av (or pip install -e \".[test]\")") from None
    return av


class FrameVideo(Protocol):
    """What a recording logger needs of a video: its static header, the samples of each
    frame as it comes, and the samples left at the end."""

    def header(self) -> rr.VideoStream: ...

    def encode(self, image: np.ndarray) -> list[tuple[int, bytes]]: ...

    def close(self) -> list[tuple[int, bytes]]: ...


class VideoEncoder:
    """H.264 Annex B packets of RGB frames of one size, one packet per frame, each as
    (frame index, bytes)."""

    def __init__(self, width_px: int, height_px: int, frame_rate_hz: float,
                 crf: int = DEFAULT_CRF):
        if width_px % 2 or height_px % 2:
            raise ImitateError(f"H.264 video needs an even image size, not {width_px}x"
                               f"{height_px} px; use an even camera width_px and height_px")
        av = _av()
        from fractions import Fraction

        codec = av.CodecContext.create("libx264", "w")
        codec.width, codec.height = width_px, height_px
        codec.pix_fmt = "yuv420p"
        rate = Fraction(frame_rate_hz).limit_denominator(1000)
        codec.time_base, codec.framerate = 1 / rate, rate
        codec.gop_size = KEYFRAME_INTERVAL
        codec.max_b_frames = 0
        codec.options = {"preset": PRESET, "tune": TUNE, "crf": str(crf), "threads": "1",
                         "bf": "0"}
        codec.open()
        self._codec = codec
        self._av = av
        self._pts = 0

    @staticmethod
    def header() -> rr.VideoStream:
        """The static part of the `rr.VideoStream` (its codec)."""
        return rr.VideoStream(codec=rr.VideoCodec.H264)

    def encode(self, image: np.ndarray) -> list[tuple[int, bytes]]:
        """The packets ready after one more (H, W, 3) uint8 RGB frame (none while the
        look-ahead fills, then one per frame)."""
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
        frame.pts = self._pts
        self._pts += 1
        return [(int(p.pts), bytes(p)) for p in self._codec.encode(frame)]

    def close(self) -> list[tuple[int, bytes]]:
        """The packets the encoder still holds, once the frames end."""
        return [(int(p.pts), bytes(p)) for p in self._codec.encode(None)]


class EncodedVideo:
    """Packets encoded before (by a `VideoEncoder`: `outputs[i]` what its i-th `encode`
    returned, `outputs[-1]` what `close` did), handed out again call by call, so a recording
    logs the very packets perception decoded."""

    def __init__(self, outputs: list[list[tuple[int, bytes]]]):
        self._outputs = list(outputs)
        self._next = 0

    header = staticmethod(VideoEncoder.header)

    def encode(self, image: np.ndarray) -> list[tuple[int, bytes]]:
        if self._next >= len(self._outputs) - 1:
            raise ImitateError(f"the video holds {len(self._outputs) - 1} frames, fewer than "
                               "the frames logged")
        self._next += 1
        return self._outputs[self._next - 1]

    def close(self) -> list[tuple[int, bytes]]:
        rest = [p for out in self._outputs[self._next:] for p in out]
        self._next = len(self._outputs)
        return rest


def decode_h264(samples: Iterable[bytes]) -> list[np.ndarray]:
    """(H, W, 3) uint8 RGB frames of H.264 Annex B samples, in order; raises `ImitateError`
    naming the sample that does not decode."""
    av = _av()
    codec = av.CodecContext.create("h264", "r")
    codec.thread_count = 1
    frames: list[np.ndarray] = []
    for i, sample in enumerate(samples):
        try:
            for packet in codec.parse(sample):
                frames += [f.to_ndarray(format="rgb24") for f in codec.decode(packet)]
        except av.FFmpegError as exc:
            raise ImitateError(f"video sample {i} does not decode as H.264 ({exc})") from None
    try:
        for packet in codec.parse(None):
            frames += [f.to_ndarray(format="rgb24") for f in codec.decode(packet)]
        frames += [f.to_ndarray(format="rgb24") for f in codec.decode(None)]
    except av.FFmpegError as exc:
        raise ImitateError(f"the video's last samples do not decode as H.264 ({exc})") from None
    return frames
