"""Names -> estimator factories: the built-ins plus plug-ins found through entry points.

A third-party package declares, in its pyproject.toml,

    [project.entry-points."vslam_bench.estimators"]
    my-filter = "my_package.module:MyFilter"

and `available()` lists it (after the built-ins; `plugins()` lists the plug-ins alone),
`create("my-filter", **params)` builds it; nothing in this project changes. `defaults()` are the
built-ins a command runs when none is named (all but `WHEN_NAMED`).

Every function taking a name also takes a configured one, "NAME[KEY=VALUE,...]"
(`estimators.configuration`): NAME's factory with those constructor keywords bound.
`configure` checks one (its keys against the constructor, its values by building it once)
and returns the name it is shown and stored under.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable
from importlib.metadata import entry_points

from estimators.configuration import ConfigurationError, canonical, parse, values
from estimators.protocol import Estimator
from estimators.robust import Robust, robust_of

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
    "fixed-lag": "estimators.fixed_lag:FixedLagSLAM",
}
# Built-ins that run only when asked for (by name or configuration), as a plug-in does: the
# fixed-lag smoother is a family whose members are its lags (`vslam-bench factor-graphs`), and
# running one by default would change every default table and its time.
WHEN_NAMED = frozenset({"fixed-lag"})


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


def defaults() -> list[str]:
    """The built-ins a command runs when none is named: every one but those in WHEN_NAMED."""
    return [name for name in BUILTINS if name not in WHEN_NAMED]


def available() -> list[str]:
    """Built-in names first (in a fixed order), then installed plug-ins sorted by name."""
    return list(BUILTINS) + plugins()


def _load(target: str) -> Callable[..., Estimator]:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _unknown(name: str) -> UnknownEstimatorError:
    return UnknownEstimatorError(f"unknown estimator {name!r}; known: {', '.join(available()) or '(none)'}")


def target(name: str) -> str:
    """Where `name` (its base, for a configuration) is defined, as "module:attribute" (a
    built-in's or a plug-in's entry point)."""
    base, _ = parse(name)
    if base in BUILTINS:
        return BUILTINS[base]
    plugins = _plugins()
    if base in plugins:
        return plugins[base].value
    raise _unknown(base)


def _base_factory(base: str) -> Callable[..., Estimator]:
    if base in BUILTINS:
        return _load(BUILTINS[base])
    plugins = _plugins()
    if base in plugins:
        try:
            return plugins[base].load()
        except Exception as exc:  # a broken plug-in must say which one it is
            raise ImportError(
                f"estimator plug-in {base!r} ({plugins[base].value}) failed to load: {exc}"
            ) from exc
    raise _unknown(base)


def _settings(name: str) -> tuple[Callable[..., Estimator], dict[str, object]]:
    """The base factory of `name` and the keywords its configuration sets."""
    base, params = parse(name)
    built = _base_factory(base)
    return built, values(built, params, repr(name))


def _bound(built: Callable[..., Estimator], settings: dict[str, object]) -> Callable[..., Estimator]:
    """`built` with a configuration's keywords bound (keeping its `ignores_robust`)."""
    if not settings:
        return built
    bound = functools.partial(built, **settings)
    if getattr(built, IGNORES_ROBUST, False):
        setattr(bound, IGNORES_ROBUST, True)
    return bound


def factory(name: str) -> Callable[..., Estimator]:
    """The class or factory registered under `name` (for a configuration, with its keywords
    bound; it keeps the base's `ignores_robust`)."""
    return _bound(*_settings(name))


def configure(name: str) -> str:
    """The name `name` is shown and stored under (a configuration's keys sorted), once its base
    is known and, for a configuration, its keys are the constructor's and it builds (else
    UnknownEstimatorError or ConfigurationError saying what is wrong and what is accepted)."""
    base, params = parse(name)
    if not params:  # a plain name is not loaded here: a broken plug-in fails its own row
        if base not in available():
            raise _unknown(base)
        return base
    built = _base_factory(base)
    settings = values(built, params, repr(name))
    try:
        built(**settings)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"estimator {name!r}: {exc}") from None
    return canonical(base, params)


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


def create_under(name: str, robust: Robust, **params) -> Estimator:
    """A new estimator `name` under the outlier policy `robust` (unless it ignores policies, or
    its configuration sets one of its own, which wins)."""
    built, settings = _settings(name)
    given = takes_robust(built, f"{name!r} ({target(name)})") and "robust" not in settings
    return _bound(built, settings)(**({"robust": robust} if given else {}), **params)


def policy_label(name: str, robust: Robust) -> str:
    """What `name` runs under `robust`: its spelling (its configuration's own, where it sets
    one), or "ignored" (see `takes_robust`)."""
    built, own = _settings(name)
    if not takes_robust(built, f"{name!r} ({target(name)})"):
        return "ignored"
    return str(robust_of(own["robust"], repr(name))) if "robust" in own else str(robust)
