"""The DLR reader and writer: the real excerpt, the frame conversion, round trips, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.data import Dataset, Step, load
from bench.core.errors import DataError
from bench.data.dlr import read_dlr, truth_path, write_dlr
from bench.data.parsing import LANDMARK_ID
from estimators import Observation, Odometry
from estimators.models import between, compose, inverse_observe, observe, wrap_angle
from estimators.registry import defaults

STEP_LINE = "STEP img.0000.pgm 0.001 -0.15 0.01 1.6e-05 -2e-09 1.4e-05 2.1e-05 -4e-08 0.00026"
LANDMARK_LINE = "LANDMARK_C -0.25 -3.1 0.93 0.0017 0.00016 0.0037 4"


@pytest.fixture
def excerpt(shared_data: Path) -> Path:
    return shared_data / "dlr" / "real_excerpt.txt"


def text(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def world_positions(dataset: Dataset, landmark: int, flip_yaw: bool = False) -> list[np.ndarray]:
    """Where each sighting of `landmark` puts it in the world, integrating the odometry."""
    pose, out = np.asarray(dataset.prior_pose, float), []
    for step in dataset.steps:
        delta = step.odometry.delta * (1, 1, -1 if flip_yaw else 1)
        pose = compose(pose, delta)
        out += [inverse_observe(pose, o.xy) for o in step.observations if o.landmark == landmark]
    return out


def test_real_excerpt_parses(excerpt: Path) -> None:
    d = load(f"dlr:{excerpt}")
    assert [len(s.observations) for s in d.steps] == [5, 1, 1]
    assert d.initial_observations == ()
    assert d.meta["images"][0] == "largemap240803e.0000.pgm"
    assert d.meta["images"][2] == "largemap240803e.2347"
    assert d.meta["skipped_lines"] == {"LANDMARK_L": 1}
    assert [len(q) for q in d.meta["quality"]] == [5, 1, 1]
    assert all(0.0 <= q <= 1.0 for row in d.meta["quality"] for q in row)
    assert [o.landmark for o in d.steps[0].observations] == [4, 6, 5, 1, 2]
    # The robot drives forward (DLR -Y), and the circles it sees lie ahead of it.
    assert all(s.odometry.delta[0] > 0.1 and abs(s.odometry.delta[1]) < 0.01 for s in d.steps)
    assert all(o.xy[0] > 1.0 for s in d.steps for o in s.observations)


def test_real_excerpt_supports_the_yaw_sign(excerpt: Path) -> None:
    """Landmark 4, seen before and after a 0.068 rad turn, lands on one world point only
    with the yaw flipped by the mirror."""
    d = read_dlr(excerpt)
    assert abs(d.steps[1].odometry.delta[2]) > 0.05
    a, b = world_positions(d, 4)
    wrong_a, wrong_b = world_positions(d, 4, flip_yaw=True)
    assert np.linalg.norm(a - b) < 0.06
    assert np.linalg.norm(wrong_a - wrong_b) > 0.3


def test_conversion_matches_a_world_built_in_dlr_coordinates(tmp_path: Path) -> None:
    """Poses and landmarks made in DLR's own (X right, Y back) coordinates, written as DLR
    lines, read back: our integrated path and landmarks are the DLR ones mirrored."""
    rng = np.random.default_rng(7)
    landmarks = {i: rng.uniform(-10, 10, 2) for i in range(6)}
    poses = [np.zeros(3)]
    for _ in range(25):
        poses.append(compose(poses[-1], [rng.uniform(-0.1, 0.1), rng.uniform(-0.5, -0.1), rng.uniform(-0.4, 0.4)]))
    lines = []
    for prev, cur in zip(poses, poses[1:]):
        d = between(prev, cur)
        lines.append(f"STEP im {text(d)} 1e-4 1e-6 2e-4 1e-6 -1e-6 3e-4")
        for i, l in landmarks.items():
            z = observe(cur, l)
            lines.append(f"LANDMARK {text(z)} 0.5 0.01 0.002 0.02 {i}")
    path = tmp_path / "world.txt"
    path.write_text("\n".join(lines) + "\n")
    d = read_dlr(path)
    mirror = np.array([[0.0, -1.0], [-1.0, 0.0]])
    ours = [np.zeros(3)]
    for step in d.steps:
        ours.append(compose(ours[-1], step.odometry.delta))
    for dlr_pose, our_pose in zip(poses, ours):
        np.testing.assert_allclose(our_pose[:2], mirror @ dlr_pose[:2], atol=1e-9)
        assert abs(wrap_angle(our_pose[2] + dlr_pose[2])) < 1e-9
    for i, l in landmarks.items():
        for seen in world_positions(d, i):
            np.testing.assert_allclose(seen, mirror @ l, atol=1e-9)
    # The covariance maps with J: var(forward) = cYY, cov(x, theta) = cov(-Y, -Phi) = cYPhi.
    cov = d.steps[0].odometry.cov
    assert (cov[0, 0], cov[1, 1], cov[0, 1], cov[0, 2], cov[1, 2]) == (2e-4, 1e-4, 1e-6, -1e-6, 1e-6)
    obs_cov = d.steps[0].observations[0].cov
    assert (obs_cov[0, 0], obs_cov[1, 1], obs_cov[0, 1]) == (0.02, 0.01, 0.002)


def random_dataset(rng: np.random.Generator, n_steps: int = 30, truth: bool = True) -> Dataset:
    def cov(n: int) -> np.ndarray:
        a = rng.normal(size=(n, n))
        return a @ a.T * rng.uniform(1e-6, 1e-1) + np.eye(n) * 1e-9

    def observations(k: int) -> tuple[Observation, ...]:
        return tuple(Observation(int(rng.integers(0, 50)), rng.normal(size=2) * 5, cov(2)) for _ in range(k))

    steps = tuple(
        Step(Odometry(rng.normal(size=3) * [0.3, 0.05, 0.2], cov(3)), observations(int(rng.integers(0, 4))))
        for _ in range(n_steps)
    )
    initial = observations(2)
    return Dataset(
        name="random",
        steps=steps,
        truth=rng.normal(size=(n_steps + 1, 3)) if truth else None,
        landmarks_truth={i: rng.normal(size=2) for i in range(5)} if truth else None,
        prior_pose=rng.normal(size=3) if truth else np.zeros(3),
        prior_cov=cov(3) if truth else np.diag([1e-6, 1e-6, 1e-8]),
        initial_observations=initial,
        meta={
            "images": tuple(f"frame.{k:04d}.pgm" for k in range(n_steps)),
            "quality": tuple(tuple(rng.uniform(0, 1, len(s.observations))) for s in steps),
            "initial_quality": tuple(rng.uniform(0, 1, len(initial))),
        },
    )


def assert_same(a: Dataset, b: Dataset) -> None:
    assert a.steps == b.steps  # messages compare their arrays exactly
    assert a.initial_observations == b.initial_observations
    assert a.stream_hash() == b.stream_hash()
    for key in ("images", "quality", "initial_quality"):
        assert a.meta[key] == b.meta[key]
    np.testing.assert_array_equal(a.prior_pose, b.prior_pose)
    np.testing.assert_array_equal(a.prior_cov, b.prior_cov)
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None:
        np.testing.assert_array_equal(a.truth, b.truth)
        assert a.landmarks_truth.keys() == b.landmarks_truth.keys()
        for i in a.landmarks_truth:
            np.testing.assert_array_equal(a.landmarks_truth[i], b.landmarks_truth[i])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_round_trip_with_truth_is_exact(tmp_path: Path, seed: int) -> None:
    original = random_dataset(np.random.default_rng(seed))
    path = tmp_path / "run.txt"
    write_dlr(original, path)
    assert truth_path(path).is_file()
    assert_same(original, read_dlr(path))


def test_round_trip_without_truth_writes_no_companion_and_removes_a_stale_one(tmp_path: Path) -> None:
    path = tmp_path / "run.txt"
    write_dlr(random_dataset(np.random.default_rng(3)), path)
    plain = random_dataset(np.random.default_rng(4), truth=False)
    write_dlr(plain, path)
    assert not truth_path(path).exists()
    back = read_dlr(path)
    assert_same(plain, back)
    assert back.truth is None and back.landmarks_truth is None


def test_real_excerpt_round_trips(tmp_path: Path, excerpt: Path) -> None:
    original = read_dlr(excerpt)
    write_dlr(original, tmp_path / "copy.txt")
    assert_same(original, read_dlr(tmp_path / "copy.txt"))


def test_writer_defaults_image_names_and_quality(tmp_path: Path) -> None:
    d = random_dataset(np.random.default_rng(5), n_steps=4, truth=False)
    bare = Dataset(d.name, d.steps, initial_observations=d.initial_observations)
    write_dlr(bare, tmp_path / "bare.txt")
    back = read_dlr(tmp_path / "bare.txt")
    assert back.steps == bare.steps
    assert len(set(back.meta["images"])) == 4
    assert set(back.meta["quality"][0]) <= {1.0}


def test_writer_rejects_meta_that_does_not_fit(tmp_path: Path) -> None:
    d = random_dataset(np.random.default_rng(6), n_steps=3, truth=False)
    for meta in ({**d.meta, "images": ("a", "b")}, {**d.meta, "images": ("a", "b c", "d")}):
        with pytest.raises(ValueError, match="image"):
            write_dlr(Dataset(d.name, d.steps, meta=meta), tmp_path / "x.txt")


BAD_LINES = {
    "truncated STEP": ([STEP_LINE.rsplit(" ", 2)[0]], 1, "truncated line.*cYPhi, cPhiPhi"),
    "truncated LANDMARK": ([STEP_LINE, LANDMARK_LINE.rsplit(" ", 1)[0]], 2, "truncated line.*ID"),
    "non-numeric": ([STEP_LINE.replace("-0.15", "-0.1x5")], 1, "field dY is not a number"),
    "nan": ([STEP_LINE, LANDMARK_LINE.replace("-3.1", "nan")], 2, "field pY is not finite"),
    "inf": ([STEP_LINE.replace("0.00026", "inf")], 1, "field cPhiPhi is not finite"),
    "non-integer id": ([STEP_LINE, LANDMARK_LINE.replace(" 4", " 4.5")], 2, "field ID is not an integer"),
    "step cov not PSD": ([STEP_LINE.replace("0.00026", "-0.00026")], 1, r"STEP covariance \(cXX.*positive definite"),
    "landmark cov not PSD": ([STEP_LINE, LANDMARK_LINE.replace("0.00016", "0.16")], 2,
                             r"LANDMARK_C covariance \(cXX cXY cYY\).*positive definite"),
    "quality above 1": ([STEP_LINE, LANDMARK_LINE.replace("0.93", "1.5")], 2, "quality is 1.5, outside 0..1"),
    "unknown tag": ([STEP_LINE, "ODOMETRY 1 2 3"], 2, "unknown tag 'ODOMETRY'"),
    "trailing field": ([STEP_LINE + " 7"], 1, "too many after cPhiPhi"),
    "no STEP": ([LANDMARK_LINE], None, "no STEP line"),
}


@pytest.mark.parametrize("case", BAD_LINES)
def test_bad_input_names_file_and_line(tmp_path: Path, case: str) -> None:
    lines, line, pattern = BAD_LINES[case]
    path = tmp_path / "bad.txt"
    path.write_text("# header\n" + "\n".join(lines) + "\n")
    with pytest.raises(DataError, match=pattern) as info:
        read_dlr(path)
    where = f"{path}:{line + 1}: " if line is not None else f"{path}: "
    assert str(info.value).startswith(where)
    assert info.value.path == str(path)


@pytest.mark.parametrize("text, pattern", [("", "empty"), ("  \n\n", "empty"), (None, "no such file")])
def test_empty_or_missing_file(tmp_path: Path, text: str | None, pattern: str) -> None:
    path = tmp_path / "f.txt"
    if text is not None:
        path.write_text(text)
    with pytest.raises(DataError, match=pattern) as info:
        read_dlr(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    "companion, pattern",
    [
        ("TRUTH 0 0 0\n", r"1 TRUTH lines for 1 STEPs \(expected 2"),
        ("TRUTH 0 0 0\nTRUTH 1 0\n", "truncated line"),
        ("PRIOR 0 0 0 1 0 0 -1 0 1\n", "PRIOR: covariance .* not positive definite"),
        ("LANDMARK_TRUTH 1 0 0\nLANDMARK_TRUTH 1 2 2\n", "landmark 1 given twice"),
        ("GROUND 1 2\n", "unknown tag 'GROUND'"),
    ],
)
def test_bad_companion_truth_file(tmp_path: Path, companion: str, pattern: str) -> None:
    path = tmp_path / "run.txt"
    path.write_text(STEP_LINE + "\n")
    truth_path(path).write_text(companion)
    with pytest.raises(DataError, match=pattern) as info:
        read_dlr(path)
    assert str(truth_path(path)) in str(info.value)


def test_the_largest_landmark_id_reads_and_runs_through_gtsam(tmp_path: Path) -> None:
    """LANDMARK_ID's bound is what the code needs: 2**56 - 1 is the largest index a GTSAM symbol
    key holds (one more is refused by gtsam itself), and a file with it runs through the batch
    optimum (every run's reference without truth) and the stream hash."""
    import gtsam

    from estimators import create
    from estimators.factors import landmark_key

    assert LANDMARK_ID.high == 2**56 - 1 and LANDMARK_ID.low == 0
    landmark_key(LANDMARK_ID.high)
    with pytest.raises(ValueError, match="too large"):
        gtsam.symbol("l", LANDMARK_ID.high + 1)
    path = tmp_path / "big.txt"
    path.write_text(f"{STEP_LINE}\n{LANDMARK_LINE[:-1]}{LANDMARK_ID.high}\n{STEP_LINE}\n{LANDMARK_LINE[:-1]}"
                    f"{LANDMARK_ID.high}\n")
    d = read_dlr(path)
    assert d.landmark_ids() == {LANDMARK_ID.high} and d.stream_hash()
    assert set(d.drive(create("batch")).landmarks()) == {LANDMARK_ID.high}
    path.write_text(path.read_text().replace(str(LANDMARK_ID.high), str(LANDMARK_ID.high + 1)))
    with pytest.raises(DataError, match=r"field ID is '72057594037927936', outside 0\.\.2\*\*56 - 1"):
        read_dlr(path)


def test_writer_refuses_an_id_the_reader_would_refuse(tmp_path: Path) -> None:
    d = random_dataset(np.random.default_rng(8), n_steps=2, truth=False)
    bad = Step(d.steps[0].odometry, (Observation(-1, [1.0, 2.0], np.eye(2)),))
    with pytest.raises(ValueError, match="landmark id -1 outside 0..2"):
        write_dlr(Dataset(d.name, (bad,)), tmp_path / "x.txt")


def test_real_excerpt_is_not_one_recording(excerpt: Path) -> None:
    """The excerpt stitches lines of different files (its third STEP is image 2347, LANDMARK_C
    of a newer file), so its two sightings of landmark 6 lie 1 m apart (some 20 sigma) while
    landmark 4's agree to 4 cm: batch-huber's Levenberg-Marquardt needs about 160 iterations
    there (its cap was 100: `vslam-bench run` on the excerpt exited 1; it is 1000 now)."""
    d = read_dlr(excerpt)
    assert d.meta["images"][1:] == ("largemap240803e.0001.pgm", "largemap240803e.2347")
    six = world_positions(d, 6)
    assert np.linalg.norm(six[0] - six[1]) > 0.9
    four = world_positions(d, 4)
    assert np.linalg.norm(four[0] - four[1]) < 0.06


def test_the_readmes_run_on_the_real_excerpt_succeeds(excerpt: Path, tmp_path: Path, capsys) -> None:
    """`vslam-bench run --dataset dlr:PATH`, as the README shows it, on the shared excerpt: every
    estimator's row ok, exit 0."""
    from bench.cli.main import main

    assert main(["run", "--dataset", f"dlr:{excerpt}", "--no-rerun", "--out", str(tmp_path / "out")]) == 0
    table = capsys.readouterr().out
    rows = [line for line in table.splitlines() if line.startswith("| ") and "| status |" not in line]
    assert len(rows) == len(defaults()) and all(line.split("|")[2].strip() == "ok" for line in rows), table
