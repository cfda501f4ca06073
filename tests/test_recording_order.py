"""A recording's data come first in the file (issue 11): `rerun rrd print results/table2.rrd | head`
shows data, not the blueprint, which bench.recordings.rerun now sends after everything else. The
order is the one `rerun rrd print` (the venv's rerun binary) reads; which chunk belongs to which
store, Rerun's own reader says."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("RERUN_ANALYTICS", "0")

import rerun.chunk as rc  # noqa: E402

from bench.recordings.rerun import EstimatorTrack, write_recording  # noqa: E402

RERUN = Path(sys.executable).with_name("rerun")  # rerun-sdk's command, beside this Python


def test_the_head_of_a_recording_is_data_and_the_blueprint_comes_last(tmp_path):
    truth = np.cumsum(np.full((11, 3), 0.1), axis=0)
    path = write_recording(tmp_path / "tiny.rrd", name="tiny", truth=truth, landmarks_truth={1: np.zeros(2)},
                           walls=None, tracks=[EstimatorTrack("ekf", truth + 0.01)])
    reader = rc.RrdReader(path)
    data = {c.id for c in reader.stream()}
    (blueprint_store,) = reader.blueprints()
    layout = {c.id for c in reader.stream(store=blueprint_store)}
    assert data and layout and not data & layout
    assert RERUN.is_file(), f"{RERUN}: rerun-sdk installs this command"
    printed = subprocess.run([str(RERUN), "rrd", "print", str(path)], capture_output=True, text=True, timeout=60,
                             env={**os.environ, "RERUN_ANALYTICS": "0"}, check=True).stdout
    order = re.findall(r"^Chunk\((chunk_\w+)\)", printed, flags=re.MULTILINE)
    assert set(order) == data | layout, "rerun rrd print and the reader disagree on the chunks"
    stores = ["data" if chunk in data else "blueprint" for chunk in order]
    assert stores == ["data"] * len(data) + ["blueprint"] * len(layout), stores
