"""Names -> estimator factories: the built-ins plus plug-ins found through entry points.

A third-party package declares, in its pyproject.toml,

    [project.entry-points."vslam_bench.estimators"]
    my-filter = "my_package.module:MyFilter"

and `available()` lists it (after the built-ins; `plugins()` lists the plug-ins alone),
`create("my-filter", **params)` builds it; nothing in this project changes.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from importlib.metadata import entry_points

from estimators.protocol import Estimator
from estimators.robust import Robust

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


IGNORES_ROBUST = "ignores_robust"  # the attribute by which a factory declares it ignores the outlier policy


def takes_robust(built: Callable[..., Estimator], label: str) -> bool:
    """Whether the factory `built` takes the outlier policy (a keyword parameter `robust`, which
    every built-in has: True) or declares, by a true `ignores_robust` attribute, that it has no
    use for one (False). One that does neither raises TypeError naming `label`: a row must say
    which policy it ran under."""
    if getattr(built, IGNORES_ROBUST, False):
        return False
    try:
        takes = "robust" in inspect.signature(built).parameters
    except (TypeError, ValueError):  # no signature to read (a builtin or extension type)
        takes = False
    if not takes:
        raise TypeError(
            f"estimator {label} neither takes the outlier policy as a keyword argument `robust` (an "
            f"estimators.robust.Robust) nor declares `{IGNORES_ROBUST} = True`; give it one of the two "
            "(README, \"Writing an estimator\")"
        )
    return True


def receives_robust(name: str) -> bool:
    """`takes_robust` of the factory registered under `name`."""
    return takes_robust(factory(name), f"{name!r} ({target(name)})")


def create_under(name: str, robust: Robust, **params) -> Estimator:
    """A new estimator `name` under the outlier policy `robust` (unless it ignores policies)."""
    built = factory(name)
    return built(**({"robust": robust} if takes_robust(built, f"{name!r} ({target(name)})") else {}), **params)


def policy_label(name: str, robust: Robust) -> str:
    """What `name` runs under `robust`: its spelling, or "ignored" (see `receives_robust`)."""
    return str(robust) if receives_robust(name) else "ignored"
