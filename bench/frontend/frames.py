"""A rendered frame through the front-end, kept for a Rerun recording: the raw image, the light
mask, the filtered image and the detections beside the front-end's own result, so a recording
shows exactly what the estimators were given (table2 re-renders the stream's frames; closed-loop
navigation keeps them as it drives)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bench.core.arrays import checked_array
from bench.frontend.pipeline import FrameResult, StreamConfig, floor_roi, process_frame
from bench.sim.render import Frame, World
from filters.light import frame_light_mask, remove_light


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One step's image pipeline: raw and filtered uint8 (H, W, 3) RGB, the light mask bool
    (H, W), and the detected circles: centres detections_px (K, 2) in pixels (u right, v down),
    radii (K,) in pixels and polarity (K,) True for a bright circle."""

    step: int
    raw: np.ndarray
    mask: np.ndarray
    filtered: np.ndarray
    detections_px: np.ndarray
    detection_radii: np.ndarray
    polarity: np.ndarray

    def __post_init__(self) -> None:
        where = f"camera frame at step {self.step}"
        raw = checked_array(self.raw, (None, None, 3), f"{where}: raw", np.uint8)
        h, w = raw.shape[:2]
        fields = {
            "raw": raw,
            "mask": checked_array(self.mask, (h, w), f"{where}: mask", bool),
            "filtered": checked_array(self.filtered, (h, w, 3), f"{where}: filtered", np.uint8),
            "detections_px": checked_array(self.detections_px, (None, 2), f"{where}: detections_px"),
        }
        k = len(fields["detections_px"])
        fields["detection_radii"] = checked_array(self.detection_radii, (k,), f"{where}: detection_radii")
        fields["polarity"] = checked_array(self.polarity, (k,), f"{where}: polarity", bool)
        for key, value in fields.items():
            object.__setattr__(self, key, value)


def frame_record(frame: Frame, pose: np.ndarray, step: int, world: World, config: StreamConfig
                 ) -> tuple[CameraFrame, FrameResult]:
    """Step `step`'s rendered frame for the recording, and `process_frame` of it (the same
    result: the filter is applied once, here)."""
    image = frame.image
    roi = floor_roi(config.camera)
    filtered = remove_light(image, roi) if config.use_filter else image
    result = process_frame(filtered, pose, world, frame.landmark_ids, frame.landmark_px,
                           replace(config, use_filter=False))
    found = result.detections
    frame = CameraFrame(
        step=step,
        raw=image,
        mask=frame_light_mask(image, roi),
        filtered=filtered,
        detections_px=np.array([d.centre for d in found], float).reshape(-1, 2),
        detection_radii=np.array([float(np.mean(d.axes)) for d in found], float),
        polarity=np.array([d.white for d in found], bool),
    )
    return frame, result
