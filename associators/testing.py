"""The conformance suite every associator, built-in or plug-in, runs in its own tests:
`check_associator("my-associator")` (or the function itself) runs every check in CHECKS and
raises a ConformanceError (an AssertionError) naming the associator and each failed check with
its reason. The problems are tiny and built from fixed seeds."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from associators.problem import NONE, Association, Detected, Predicted
from associators.registry import Associator, get


class ConformanceError(AssertionError):
    """An associator failed one or more checks."""


def _separated(seed: int = 0, m: int = 5) -> tuple[Predicted, Detected, tuple[int, ...]]:
    """m landmarks 1 m apart or more, predicted to 1 cm; detections of m - 1 of them (1 cm off)
    in a shuffled order and one clutter 3 m from every landmark: the one right answer."""
    rng = np.random.default_rng(seed)
    z = np.column_stack([np.arange(m) * 1.5 + 1.0, rng.uniform(-1.0, 1.0, m)])
    ids = rng.choice(1000, m, replace=False)
    order = rng.permutation(m - 1)
    points = np.vstack([z[order] + rng.normal(0.0, 0.01, (m - 1, 2)), [[z[:, 0].mean(), 5.0]]])
    truth = tuple(int(ids[k]) for k in order) + (NONE,)
    return (Predicted(ids, z, 0.01**2 * np.eye(2 * m)), Detected(points, np.tile(np.eye(2) * 0.01**2, (m, 1, 1))),
            truth)


def check_output(associate: Associator) -> None:
    predicted, detected, _ = _separated()
    out = associate(predicted, detected)
    assert isinstance(out, Association), f"returns {type(out).__name__}, not an Association"
    assert len(out.ids) == len(detected.z), f"{len(out.ids)} ids for {len(detected.z)} detections"
    known = set(predicted.ids.tolist())
    paired = [i for i in out.ids if i != NONE]
    assert all(isinstance(i, int) for i in out.ids), f"ids are not all int: {out.ids}"
    assert set(paired) <= known, f"ids {sorted(set(paired) - known)} are not among the predicted {sorted(known)}"
    assert len(paired) == len(set(paired)), f"a landmark paired twice: {out.ids}"
    assert np.isfinite(out.joint_nis) and out.joint_nis >= 0, f"joint_nis {out.joint_nis} is not finite and >= 0"


def check_separated(associate: Associator) -> None:
    for seed in range(3):
        predicted, detected, truth = _separated(seed)
        got = associate(predicted, detected).ids
        assert got == truth, f"well-separated landmarks (seed {seed}): {got}, expected {truth}"


def _competing() -> tuple[Predicted, Detected]:
    """Two detections inside one landmark's gate, one nearer (a landmark and clutter beside it),
    a second landmark 2 m on: whichever comes first, only one of them may take the first."""
    predicted = Predicted([7, 9], [[1.0, 0.0], [3.0, 0.0]], 0.2**2 * np.eye(4))
    return predicted, Detected([[1.05, 0.0], [1.4, 0.0]], np.tile(np.eye(2) * 0.01**2, (2, 1, 1)))


def check_order(associate: Associator) -> None:
    for predicted, detected in (_separated(1)[:2], _competing()):
        flip = np.arange(len(detected.z))[::-1]
        a = associate(predicted, detected).ids
        b = associate(predicted, Detected(detected.z[flip], detected.cov[flip])).ids
        assert tuple(b[::-1]) == a, f"the answer depends on the detections' order: {a} against {tuple(b[::-1])}"


def check_determinism(associate: Associator) -> None:
    predicted, detected, _ = _separated(2)
    assert associate(predicted, detected) == associate(predicted, detected), "two calls answer differently"


def check_empty(associate: Associator) -> None:
    nothing = Predicted(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 0)))
    one = Detected([[1.0, 0.0]], [np.eye(2)])
    assert associate(nothing, one).ids == (NONE,), "a detection with no landmark predicted must pair with none"
    none = Detected(np.zeros((0, 2)), np.zeros((0, 2, 2)))
    assert associate(Predicted([4], [[1.0, 0.0]], np.eye(2)), none).ids == (), "no detections: no ids"


CHECKS: tuple[Callable[[Associator], None], ...] = (check_output, check_separated, check_order, check_determinism,
                                                   check_empty)


def check_associator(name_or_function: str | Associator) -> None:
    """Run every check in CHECKS; raise ConformanceError naming the associator and each failed
    check with its reason (an exception other than an AssertionError fails its check too)."""
    associate = get(name_or_function) if isinstance(name_or_function, str) else name_or_function
    label = repr(name_or_function) if isinstance(name_or_function, str) else getattr(
        associate, "__qualname__", repr(associate))
    failures = {}
    for check in CHECKS:
        try:
            check(associate)
        except AssertionError as exc:
            failures[check.__name__] = str(exc)
        except Exception as exc:
            failures[check.__name__] = f"raised {type(exc).__name__}: {exc}"
    if failures:
        raise ConformanceError(f"associator {label} failed {len(failures)} check(s):\n"
                               + "\n".join(f"  {name}: {why}" for name, why in failures.items()))
