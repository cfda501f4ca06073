"""Nearest neighbour with an individual-compatibility gate: the pairs of detection and landmark
taken in order of their squared Mahalanobis distance, each detection and each landmark at most
once, a pair only if its distance is inside the chi-square gate. Cheap, and wrong wherever an
error of the pose shifts every prediction by more than the spacing of the landmarks."""

from __future__ import annotations

import numpy as np

from associators.gates import DEFAULT_PROBABILITY, gate, individual, joint_nis
from associators.problem import NONE, Association, Detected, Predicted


def nearest_neighbour(predicted: Predicted, detected: Detected, probability: float = DEFAULT_PROBABILITY
                      ) -> Association:
    """The greedy globally nearest pairing, each pair inside the gate of `probability`."""
    n = len(detected.z)
    d2 = individual(predicted, detected)
    limit = gate(2, probability)
    ids = [NONE] * n
    pairs: list[tuple[int, int]] = []
    taken: set[int] = set()
    flat = np.argsort(d2, axis=None, kind="stable") if d2.size else np.zeros(0, int)
    for i, j in zip(*np.unravel_index(flat, d2.shape)):
        if d2[i, j] > limit:
            break
        if ids[i] == NONE and j not in taken:
            ids[i] = int(predicted.ids[j])
            taken.add(int(j))
            pairs.append((int(i), int(j)))
    return Association(tuple(ids), joint_nis(predicted, detected, pairs), explored=int(d2.size))
