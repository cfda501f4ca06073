"""Names -> estimator factories: the built-ins plus plug-ins found through entry points.

A third-party package declares, in its pyproject.toml,

    [project.entry-points."vslam_bench.estimators"]
    my-filter = "my_package.module:MyFilter"

and `available()` lists it (after the built-ins; `plugins()` lists the plug-ins alone),
`create("my-filter", **params)` builds it; nothing in this project changes.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points

from estimators.protocol import Estimator

ENTRY_POINT_GROUP = "vslam_bench.estimators"

# name -> "module:attribute", imported lazily so that `import estimators` stays cheap and a
# broken optional dependency (gtsam) only affects the estimators that need it.
BUILTINS: dict[str, str] = {
    "ekf": "estimators.ekf:EKFSLAM",
    "ekf-fej": "estimators.ekf_fej:FEJEKFSLAM",
    "ckf": "estimators.ckf:CKFSLAM",
    "srckf": "estimators.srckf:SRCKFSLAM",
    "isam2": "estimators.isam2:ISAM2SLAM",
    "batch": "estimators.batch:BatchSLAM",
    "isam2-huber": "estimators.isam2:huber",
    "batch-huber": "estimators.batch:huber",
}


class UnknownEstimatorError(KeyError):
    """Raised for a name that is neither built in nor installed as a plug-in."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


def _plugins() -> dict[str, object]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def plugins() -> list[str]:
    """The installed plug-ins, sorted by name (an entry point named like a built-in is not one:
    the built-in wins)."""
    return sorted(n for n in _plugins() if n not in BUILTINS)


def available() -> list[str]:
    """Built-in names first (in a fixed order), then installed plug-ins sorted by name."""
    return list(BUILTINS) + plugins()


def _load(target: str) -> Callable[..., Estimator]:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def target(name: str) -> str:
    """Where `name` is defined, as "module:attribute" (a built-in's or a plug-in's entry point)."""
    if name in BUILTINS:
        return BUILTINS[name]
    plugins = _plugins()
    if name in plugins:
        return plugins[name].value
    raise UnknownEstimatorError(
        f"unknown estimator {name!r}; known: {', '.join(available()) or '(none)'}"
    )


def factory(name: str) -> Callable[..., Estimator]:
    """The class or factory registered under `name`."""
    if name in list(BUILTINS):
        return _load(BUILTINS[name])
    plugins = _plugins()
    if name in plugins:
        try:
            return plugins[name].load()
        except Exception as exc:  # a broken plug-in must say which one it is
            raise ImportError(
                f"estimator plug-in {name!r} ({plugins[name].value}) failed to load: {exc}"
            ) from exc
    raise UnknownEstimatorError(
        f"unknown estimator {name!r}; known: {', '.join(available()) or '(none)'}"
    )


def create(name: str, **params) -> Estimator:
    """A new estimator registered under `name`, built with `params`."""
    return factory(name)(**params)
