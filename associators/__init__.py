"""Data association: which landmark, if any, each detection of a frame is the image of (issue 14).

An associator is a pure function of what an estimator predicts (`Predicted`: the landmarks'
predicted observations and their joint covariance at the current pose) and what the front-end
detected (`Detected`), returning an `Association`. Built-ins: `nearest_neighbour` (individual
compatibility, greedy) and `jcbb` (joint compatibility branch and bound, Neira and Tardos 2001).
`available()` and `get(name)` include plug-ins (entry points `vslam_bench.associators`), and
`associators.testing.check_associator` is the conformance suite a plug-in runs in its tests.
This package depends on numpy and scipy only, never on `bench` nor on the other libraries: the
estimator side hands it arrays. scipy loads when a gate is first computed, so that naming or
checking an associator, as every `vslam-bench run` does, keeps it out of the command.
"""

from associators.jcbb import jcbb
from associators.nearest import nearest_neighbour
from associators.problem import Association, Detected, Predicted
from associators.registry import ENTRY_POINT_GROUP, UnknownAssociatorError, available, get

__all__ = ["ENTRY_POINT_GROUP", "Association", "Detected", "Predicted", "UnknownAssociatorError", "available", "get",
           "jcbb", "nearest_neighbour"]
