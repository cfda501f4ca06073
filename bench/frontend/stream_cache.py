"""The observation stream's cache on disk: one .npz per configuration hash, read without pickle.

An entry describes itself (its key, the configuration hash, the front-end's code version and a
checksum of its arrays) and is written and verified by the run cache's machinery
(`bench.core.run_cache.write_entry` / `read_entry`): written atomically through a temporary file
of its own, and on read checked against what was asked for, its observations rebuilt through
the rules of `Observation`'s validation (the checks a fresh stream's pass; a column at once,
`bench.core.dataset.checked_observations`). A damaged or wrong entry is
reported, removed and rebuilt by the caller, never an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.core.dataset import checked_observations, observation_columns
from bench.core.entries import Arrays, expect, read_entry, shaped, write_entry
from bench.frontend.pipeline import FEATURES
from estimators import Observation

PerPose = tuple[tuple[Observation, ...], ...]
FORMAT = "stream-4"  # bump when the entry layout changes


def save_stream(path: Path, sightings: PerPose, counts: np.ndarray, features: np.ndarray, config_hash: str,
                code_version: str) -> None:
    """Write a stream (its sightings per pose, clutter's with the id -1; its counts per pose; the
    detector's features of each sighting, (S, F)) to
    `path`, with what it is the stream of (its configuration hash, the front-end's code version)."""
    step = [t for t, obs in enumerate(sightings) for _ in obs]
    landmark, xy, cov = observation_columns([o for obs in sightings for o in obs])
    write_entry(path, {
        "format": np.array(FORMAT),
        "key": np.array(path.stem),
        "config_hash": np.array(config_hash),
        "code_version": np.array(code_version),
        "step": np.array(step, dtype=np.int64),
        "landmark": landmark,
        "xy": xy,
        "cov": cov,
        "counts": np.asarray(counts, dtype=np.int64),
        "features": np.asarray(features, dtype=float),
    })


def load_stream(path: Path, digest: str, n_poses: int, code_version: str, notes: list[str]
                ) -> tuple[PerPose, np.ndarray, np.ndarray] | None:
    """The sightings and counts per pose and the sightings' features stored at `path`, checked to be the stream of
    configuration `digest` and `code_version` with n_poses frames; None if there is none, or
    if it is damaged or another's (then said in `notes` and removed: build it again)."""
    return read_entry(path, lambda arrays: _stream_of(arrays, path.stem, digest, n_poses, code_version), notes)


def _stream_of(z: Arrays, key: str, digest: str, n_poses: int, code_version: str
               ) -> tuple[PerPose, np.ndarray, np.ndarray]:
    """The stream in a verified entry, checked to be the one asked for (else ValueError)."""
    for field, wanted in (("format", FORMAT), ("key", key), ("config_hash", digest), ("code_version", code_version)):
        expect(z, field, wanted)
    counts = shaped(z, "counts", (n_poses, 4))
    step = shaped(z, "step", (-1,))
    n = len(step)
    if n and not (0 <= step.min() and step.max() < n_poses):
        raise ValueError(f"an observation's pose index lies outside 0..{n_poses - 1}")
    per_step: list[list[Observation]] = [[] for _ in range(n_poses)]
    made = checked_observations(shaped(z, "landmark", (n,)), shaped(z, "xy", (n, 2)), shaped(z, "cov", (n, 2, 2)),
                                "the stream's observations")
    for t, observation in zip(step.tolist(), made):
        per_step[t].append(observation)
    if [sum(o.landmark >= 0 for o in seen) for seen in per_step] != counts[:, 1].tolist():
        raise ValueError("the identified sightings per pose differ from the matched counts")
    if any(len(seen) > n for seen, n in zip(per_step, counts[:, 0].tolist())):
        raise ValueError("a pose has more sightings than detections")
    features = shaped(z, "features", (n, len(FEATURES)))
    if not np.all(np.isfinite(features)):
        raise ValueError("a sighting's features are not finite")
    return tuple(tuple(o) for o in per_step), counts, features
