"""The observation stream is seeded per frame: built in parallel chunks it equals the serial
build, and the Rerun recording re-renders exactly the frames the stream saw."""

from __future__ import annotations

import numpy as np

from bench.frontend.stream import build_stream
from bench.frontend.scenario import Scenario, true_odometry
from bench.recordings.table2 import camera_frames

STEPS = 24


def test_parallel_chunks_build_the_same_stream_as_one_process():
    scenario = Scenario(max_steps=STEPS, cache_dir=None)
    truth = scenario.route.truth
    args = (scenario.world, truth, true_odometry(truth), scenario.stream_config)
    serial = build_stream(*args, cache_dir=None, quiet=True, workers=1)
    parallel = build_stream(*args, cache_dir=None, quiet=True, workers=2)
    assert serial.config_hash == parallel.config_hash
    np.testing.assert_array_equal(serial.counts, parallel.counts)
    assert serial.counts[:, 1].sum() > STEPS  # circles were really observed
    assert len(serial.observations) == len(parallel.observations) == STEPS + 1
    for a, b in zip(serial.observations, parallel.observations):
        assert [o.landmark for o in a] == [o.landmark for o in b]
        for oa, ob in zip(a, b):
            np.testing.assert_array_equal(oa.xy, ob.xy)
            np.testing.assert_array_equal(oa.cov, ob.cov)


def test_the_recording_shows_the_frames_the_stream_saw():
    scenario = Scenario(max_steps=STEPS, cache_dir=None)
    stream = scenario.stream(quiet=True)
    shown = list(camera_frames(scenario, every=6))
    assert [f.step for f in shown] == [0, 6, 12, 18, 24]
    detections = [len(f.detections_px) for f in shown]
    assert detections == [int(stream.counts[f.step, 0]) for f in shown]
    assert sum(detections) > 0


def test_frames_rendered_in_workers_equal_those_rendered_here():
    scenario = Scenario(max_steps=STEPS, cache_dir=None)
    here = list(camera_frames(scenario, every=8))
    there = list(camera_frames(scenario, every=8, workers=2))
    assert [f.step for f in there] == [f.step for f in here] == [0, 8, 16, 24]
    for a, b in zip(here, there):
        np.testing.assert_array_equal(a.raw, b.raw)
        np.testing.assert_array_equal(a.filtered, b.filtered)
        np.testing.assert_array_equal(a.detections_px, b.detections_px)
