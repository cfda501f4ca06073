"""Joint compatibility branch and bound (Neira and Tardos 2001): the largest set of pairings of
detections with landmarks that are individually and jointly compatible (the joint squared
Mahalanobis distance of the whole set inside the chi-square gate of its 2k degrees of freedom),
the smallest joint distance among the largest. Joint compatibility sees the cross terms of the
predictions, so a coherent shift of every prediction, an error of the pose, is told from
independent misfits; nearest neighbour cannot.

The search visits detections with the fewest compatible landmarks first and each detection's
candidates nearest first. A branch is cut when it can no longer pair more detections than the
best found (or as many with a smaller distance), or when its joint distance already exceeds the
gate of the largest set it could still grow to: the distance only grows as pairs are added.
The published algorithm holds each partial set to the gate of its own size instead, which can
cut a set that is compatible once complete; this bound finds exactly the set defined above.
`budget` bounds the pairings tried: past it the best found is returned, marked `exhausted`.
"""

from __future__ import annotations

import numpy as np

from associators.gates import DEFAULT_PROBABILITY, Joint, gate, individual
from associators.problem import NONE, Association, Detected, Predicted

DEFAULT_BUDGET = 20_000  # pairings tried per frame


def jcbb(predicted: Predicted, detected: Detected, probability: float = DEFAULT_PROBABILITY,
         budget: int = DEFAULT_BUDGET) -> Association:
    """The jointly compatible pairing with the most pairs (then the smallest joint distance)."""
    if budget < 1:
        raise ValueError(f"jcbb: budget must be >= 1, got {budget}")
    n = len(detected.z)
    d2 = individual(predicted, detected)
    compatible = d2 <= gate(2, probability)
    order = [int(i) for i in np.argsort(compatible.sum(axis=1), kind="stable")]
    candidates = [[int(j) for j in sorted(np.flatnonzero(compatible[i]), key=lambda j: d2[i, j])] for i in order]
    limits = [gate(2 * k, probability) if k else 0.0 for k in range(n + 1)]  # by the number of pairs
    joint = Joint(predicted, detected)
    used: set[int] = set()
    best_pairs: list[tuple[int, int]] = []
    best_nis = 0.0
    explored = 0
    exhausted = False

    def hopeless(level: int, paired: int, nis: float) -> bool:
        """Whether a hypothesis of `paired` pairs at `level` can no longer beat the best."""
        most = paired + len(order) - level
        return most < len(best_pairs) or (most == len(best_pairs) and nis >= best_nis and best_pairs != [])

    def search(level: int) -> None:
        nonlocal best_pairs, best_nis, explored, exhausted
        paired = len(joint.pairs)
        if level == len(order):
            inside = joint.nis <= limits[paired]
            if inside and (paired > len(best_pairs) or (paired == len(best_pairs) and joint.nis < best_nis)):
                best_pairs, best_nis = list(joint.pairs), joint.nis
            return
        i = order[level]
        for j in candidates[level]:
            if exhausted:
                return
            if j in used or hopeless(level + 1, paired + 1, joint.nis):
                continue
            explored += 1
            if explored > budget:
                exhausted = True
                return
            grown = joint.extended(i, j)
            if grown is None:
                continue
            nis = float(grown[1] @ grown[1])
            if nis > limits[paired + 1 + len(order) - level - 1] or hopeless(level + 1, paired + 1, nis):
                continue
            joint.push(i, j, grown)
            used.add(j)
            search(level + 1)
            joint.pop()
            used.discard(j)
        if not exhausted and not hopeless(level + 1, paired, joint.nis):
            search(level + 1)  # detection i paired with none

    search(0)
    ids = [NONE] * n
    for i, j in best_pairs:
        ids[i] = int(predicted.ids[j])
    return Association(tuple(ids), best_nis, explored, exhausted)
