"""Perception from pixels alone: frames -> detections -> tracks -> fluents -> behaviour
segments -> the demonstration model, scored against ground truth where there is some.

    seen = observe_frames(episode.frames, episode.camera, episode.frame_period_s)
    seen.model   # the DemonstrationModel correspond imitates
"""

from world.lazy import lazy_exports

_EXPORTS = {
    "observe_frames": "pipeline", "Observation": "pipeline", "Scores": "pipeline",
    "score": "pipeline", "PERCEPTION": "records", "Detection": "records",
    "FrameDetections": "records", "Tracks": "records", "Fluents": "fluents",
    "Segments": "segment", "DemonstrationModel": "model", "demonstration_model": "model",
    "read_recording": "io", "RecordedEpisode": "io",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
