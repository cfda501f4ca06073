"""SLAM estimators behind one interface (see `estimators.protocol.Estimator`).

`available()` lists built-ins and installed plug-ins, `create(name, **params)` builds one, and
`estimators.testing.check_estimator` is the conformance suite a plug-in runs in its own tests.
This package depends on numpy, gtsam and filterpy only, never on `bench`.
"""

from estimators.messages import Observation, Odometry
from estimators.protocol import Estimator
from estimators.registry import ENTRY_POINT_GROUP, UnknownEstimatorError, available, create

__all__ = [
    "ENTRY_POINT_GROUP",
    "Estimator",
    "Observation",
    "Odometry",
    "UnknownEstimatorError",
    "available",
    "create",
]
