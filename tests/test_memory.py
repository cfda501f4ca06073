"""Memory per step bounded (issue 11): a long data set's steps are arrays whose messages are made
when read (bit-equal to the constructors'), the runner records its poses into one preallocated
array each, and what a step costs (tracemalloc) stays under a generous bound. The benchmark is
`vslam-bench perf-memory` (results/memory.md); here only its small invariants and its report."""

from __future__ import annotations

import pickle
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from bench.core.dataset import Dataset, RaggedRows, StepArrays, StepsBuilder, checked_observations, observation_columns
from bench.core.runner import run_one
from bench.data.dlr import read_dlr, write_dlr
from bench.experiments.perf_memory import FLOOR_STEPS, MemoryRun, PerfMemoryResult, long_run
from bench.reports.perf_memory import markdown
from estimators import Observation, Odometry
from test_runner import DeadReckoning, simulated

STEPS = 2000


@pytest.fixture(scope="module")
def long_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("long") / "long.txt"
    write_dlr(long_run(STEPS), path)
    return path


def test_a_dlr_file_reads_as_step_arrays_equal_to_the_messages_its_lines_make(long_file):
    data = read_dlr(long_file)
    assert isinstance(data.steps, StepArrays) and isinstance(data.meta["quality"], RaggedRows)
    assert data.steps == long_run(STEPS).steps and len(data.steps) == STEPS
    for step in (data.steps[0], data.steps[-1], data.steps[STEPS // 2]):
        rebuilt = Odometry(step.odometry.delta, step.odometry.cov)  # the constructor's checks and symmetrising
        assert rebuilt.delta.tobytes() == step.odometry.delta.tobytes()
        assert rebuilt.cov.tobytes() == step.odometry.cov.tobytes()
        for obs in step.observations:
            again = Observation(obs.landmark, obs.xy, obs.cov)
            assert type(obs.landmark) is int and again == obs and again.cov.tobytes() == obs.cov.tobytes()
            assert not obs.xy.flags.writeable and not obs.cov.flags.writeable
    assert data.steps[1:3] == tuple(data.steps)[1:3] and isinstance(data.steps[1:3], tuple)
    assert data.meta["quality"][5] == (1.0,) * len(data.steps[5].observations)


def test_step_arrays_pickle_checked_and_read_only(long_file):
    steps = read_dlr(long_file).steps
    back = pickle.loads(pickle.dumps(steps))
    assert back == steps and not back.xy.flags.writeable and not back.deltas.flags.writeable


def test_step_arrays_refuse_what_a_message_would_refuse():
    builder = StepsBuilder()
    builder.step(Odometry([0.1, 0.0, 0.0], np.eye(3) * 1e-4))
    builder.observe(Observation(4, [1.0, 2.0], np.eye(2) * 1e-2))
    steps = builder.build()
    assert len(steps) == 1 and steps[0].observations[0].landmark == 4
    fields = dict(deltas=steps.deltas, odometry_covs=steps.odometry_covs, starts=steps.starts,
                  landmarks=steps.landmarks, xy=steps.xy, covs=steps.covs)
    for name, bad, words in (("covs", -np.eye(2)[None], "not positive definite"),
                             ("covs", np.array([[[1.0, 0.5], [0.0, 1.0]]]), "not symmetric"),
                             ("xy", np.array([[np.nan, 0.0]]), "non-finite"),
                             ("starts", np.array([0, 2]), "increasing index"),
                             ("deltas", np.zeros((1, 2)), "shape")):
        with pytest.raises(ValueError, match=words):
            StepArrays(**{**fields, name: bad})


def test_checked_observations_equal_the_constructors_and_refuse_what_it_refuses():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(6, 2, 2))
    covs = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(2)
    made = [Observation(i, p, c) for i, p, c in zip(range(6), rng.normal(size=(6, 2)), covs)]
    columns = observation_columns(made)
    fast = checked_observations(*columns, "stream")
    assert fast == made and all(o.xy.tobytes() == m.xy.tobytes() for o, m in zip(fast, made))
    assert not fast[0].xy.flags.writeable and not fast[0].cov.flags.writeable
    for k, bad, words in ((2, -np.eye(2)[None].repeat(6, 0), "not positive definite"),
                          (2, np.array([[[1.0, 0.5], [0.0, 1.0]]]).repeat(6, 0), "not symmetric"),
                          (1, np.full((6, 2), np.nan), "non-finite"),
                          (0, np.arange(5), "shape")):
        with pytest.raises(ValueError, match=f"stream: .*{words}"):
            checked_observations(*columns[:k], bad, *columns[k + 1:], "stream")


class Still:
    """Keeps nothing per step (its trajectory is made at the end): what run_one itself costs."""

    cheap_pose_covariance = True

    def reset(self, pose, cov) -> None:
        self.steps, self.cov = 0, np.array(cov, float)

    def predict(self, odometry) -> None:
        self.steps += 1

    def update(self, observations) -> None:
        pass

    def pose(self):
        return np.zeros(3), self.cov.copy()

    def landmarks(self):
        return {}

    def trajectory(self):
        return np.zeros((self.steps + 1, 3))


def test_run_one_records_the_poses_into_one_array_each_filled_in_place(long_file):
    data = read_dlr(long_file)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        result = run_one("still", Still, data, progress="never")
        peak = tracemalloc.get_traced_memory()[1] - before
    finally:
        tracemalloc.stop()
    assert result.ok and result.pose_means.shape == (STEPS + 1, 3) and result.pose_covariances.shape == (STEPS + 1, 3, 3)
    # the recorded arrays (96 B a step) and the trajectory twice (48 B); an array per pose took 330 B more
    assert peak / STEPS < 300, f"{peak / STEPS:.0f} bytes a step"


def test_run_one_records_exactly_what_pose_said():
    data = simulated(n_steps=25)
    result = run_one("dr", DeadReckoning, data, progress="never")
    est = DeadReckoning()
    means, covs = [], []
    for _ in data.feed(est):
        mean, cov = est.pose()
        means.append(mean)
        covs.append(cov)
    assert result.pose_means.tobytes() == np.array(means).tobytes()
    assert result.pose_covariances.tobytes() == np.array(covs).tobytes()


class WrongShape(DeadReckoning):
    def pose(self):
        mean, cov = super().pose()
        return mean[:, None], cov


def test_a_pose_of_the_wrong_shape_fails_its_run_saying_so():
    result = run_one("wrong", WrongShape, simulated(n_steps=5), progress="never")
    assert result.error == "step 0: ValueError: pose() mean has shape (3, 1), expected (3,)"


def test_reading_a_long_file_costs_a_bounded_number_of_bytes_a_step(long_file):
    """Held: the arrays (about 270 B a step with three sightings), the image names, qualities and
    truth; at the peak the lines being read. As message objects it held 2,000 B and peaked at 3,200."""
    tracemalloc.start()
    try:
        data = read_dlr(long_file)
        held, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(data.steps) == STEPS
    assert held / STEPS < 600 and peak / STEPS < 800, f"{held / STEPS:.0f} B held, {peak / STEPS:.0f} B at the peak"


def test_the_long_run_is_laps_of_one_loop_with_its_truth():
    data = long_run(1300)
    assert isinstance(data, Dataset) and data.truth.shape == (1301, 3)
    assert {len(s.observations) for s in data.steps} <= {1, 2, 3} and len(data.initial_observations) == 3
    assert data.landmark_ids() <= set(data.landmarks_truth)
    np.testing.assert_allclose(data.truth[600], data.truth[0], atol=1e-9)  # one lap is 600 steps


def test_the_memory_report_states_the_floor_the_growth_and_the_target():
    runs = tuple(MemoryRun(name, n, False, peak, 1.0, None if peak == 2000 else 0)
                 for name, peaks in (("ekf", (220, 240, 280)), ("isam2", (225, 400, 2000)))
                 for n, peak in zip((FLOOR_STEPS, 20_000, 200_000), peaks))
    result = PerfMemoryResult((20_000, 200_000), ("ekf", "isam2"), 600.0, 215.0,
                              runs + (MemoryRun("ekf", 20_000, True, 300.0, 9.0, 0), MemoryRun("ekf", 200_000, True, 350.0, 90.0, 0)))
    assert result.bytes_per_step("ekf") == pytest.approx(40 * 2**20 / 180_000) and result.bytes_per_step("isam2") is None
    text = markdown(result, "vslam-bench perf-memory")
    assert "Command: `vslam-bench perf-memory`" in text and "Machine: " in text
    assert f"| ekf | 220 | 240 | 280 | {40 * 2**20 / 180_000:.0f} | 1 / 1 / 1 | <= 286 MiB at 200,000 steps: met |" in text
    assert "| isam2 | 225 | 400 | >= 2000 (killed after 600 s) | n/a |" in text and "none (a smoother)" in text
    assert "peak at 215 MiB" in text and "ekf peaks at 300 MiB on 20,000 steps (9 s; 240 MiB without it) and 350 MiB on 200,000 steps (90 s; 280 MiB without it)" in text


HEAVY = ("gtsam", "rerun", "cv2", "matplotlib", "scipy", "scipy.stats", "bench.frontend.scenario")


def test_a_filter_run_without_recording_loads_none_of_the_heavy_libraries(long_file, tmp_path):
    """The floor of the long run's peak: `run` imports only its own command, so an EKF on a DLR file
    with --no-rerun never loads GTSAM, Rerun, OpenCV, matplotlib, scipy (nor its stats) or the building."""
    script = ("import sys; from bench.cli.main import main; code = main(sys.argv[1:]); "
              f"print(sorted(m for m in {HEAVY!r} if m in sys.modules)); sys.exit(code)")
    argv = ["run", "--dataset", f"dlr:{long_file}", "--estimator", "ekf", "--progress", "never", "--out",
            str(tmp_path), "--no-rerun"]
    done = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "[]", f"loaded: {done.stdout.splitlines()[-1]}"
    assert (tmp_path / "metrics.json").is_file()
