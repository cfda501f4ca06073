"""A rendered frame through the front-end, kept for a Rerun recording: the raw image, the light
mask, the filtered image and the detections beside the front-end's own result, so a recording
shows exactly what the estimators were given (table2 re-renders the stream's frames; closed-loop
navigation keeps them as it drives)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bench.frontend.stream import FrameResult, StreamConfig, floor_roi, process_frame
from bench.recordings.rerun import CameraFrame
from bench.sim.render import World
from filters.light import frame_light_mask, remove_light


def frame_record(image: np.ndarray, pose: np.ndarray, step: int, world: World, visible_ids: np.ndarray,
                 config: StreamConfig) -> tuple[CameraFrame, FrameResult]:
    """Step `step`'s frame for the recording, and `process_frame(image, pose, world,
    visible_ids, config)` (the same result: the filter is applied once, here)."""
    roi = floor_roi(config.camera)
    filtered = remove_light(image, roi) if config.use_filter else image
    result = process_frame(filtered, pose, world, visible_ids, replace(config, use_filter=False))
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
