"""Estimator configurations as names: "isam2[relinearize_threshold=0.05,relinearize_skip=1]" is
the registry's "isam2" built with those constructor keywords, "ekf[robust=none]" the EKF without
an outlier policy, and a plug-in's keywords work alike. A configuration is a name like any other:
it names a row, a run-cache entry (a configuration is part of its key) and a recording's track,
so settings are compared without editing code.

Syntax: NAME[KEY=VALUE,KEY=VALUE,...]. Each value is read as its constructor parameter is
annotated (bool: true/false/yes/no/1/0; int; float; None: none; anything else: the text), and
the keys are sorted in the name a configuration is shown and stored under (`canonical`), so the
same settings in another order are the same configuration. `parse` checks the syntax only;
`estimators.registry.configure` checks the keys against the constructor and builds it once.
"""

from __future__ import annotations

import inspect
import re
import types
import typing
from collections.abc import Callable, Mapping

NAME = re.compile(r"^(?P<base>[^\[\]]+?)(?:\[(?P<params>.*)\])?$")
KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
TRUE, FALSE = ("true", "yes", "1"), ("false", "no", "0")


class ConfigurationError(ValueError):
    """A configured estimator name that cannot be built: its message says which key or value
    and what is accepted."""


def parse(spec: str) -> tuple[str, dict[str, str]]:
    """NAME[KEY=VALUE,...] as (NAME, {KEY: VALUE text}); a plain name has no keywords."""
    match = NAME.match(spec.strip())
    if match is None:
        raise ConfigurationError(f"estimator {spec!r}: expected NAME or NAME[KEY=VALUE,...]")
    base, text = match.group("base").strip(), match.group("params")
    params: dict[str, str] = {}
    if text is None:
        return base, params
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = (s.strip() for s in item.partition("="))
        if not sep or not KEY.match(key) or not value:
            raise ConfigurationError(f"estimator {spec!r}: {item!r} is not KEY=VALUE")
        if key in params:
            raise ConfigurationError(f"estimator {spec!r}: {key!r} is given twice")
        params[key] = value
    if not params:
        raise ConfigurationError(f"estimator {spec!r}: no KEY=VALUE inside the brackets")
    return base, params


def canonical(base: str, params: Mapping[str, str]) -> str:
    """The name a configuration is shown and stored under: its keys sorted."""
    if not params:
        return base
    return f"{base}[{','.join(f'{k}={params[k]}' for k in sorted(params))}]"


def keywords(built: Callable) -> dict[str, inspect.Parameter]:
    """The parameters of `built` a configuration may set (every one passable by keyword)."""
    try:
        signature = inspect.signature(built)
    except (TypeError, ValueError):
        return {}
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return {name: p for name, p in signature.parameters.items() if p.kind in kinds}


def _hints(built: Callable) -> dict[str, object]:
    target = built.__init__ if inspect.isclass(built) else built
    try:
        return typing.get_type_hints(target)
    except Exception:  # an annotation that cannot be resolved: read values as literals
        return {}


def _members(hint: object) -> tuple[object, ...]:
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        return typing.get_args(hint)
    return (hint,)


def convert(text: str, hint: object) -> object:
    """`text` read as the annotation `hint` asks (any annotation: bool, int, float, None in that
    order, else the text itself); ValueError if it fits none of the annotated types."""
    members = _members(hint) if hint is not None else (bool, int, float, type(None), str)
    lowered = text.lower()
    for member in members:
        if member is type(None) and lowered == "none":
            return None
        if member is bool and lowered in TRUE + FALSE:
            return lowered in TRUE
        if member is int:
            try:
                return int(text)
            except ValueError:
                pass
        if member is float:
            try:
                return float(text)
            except ValueError:
                pass
    if any(m is str or (m not in (bool, int, float, type(None))) for m in members):
        return text  # a str, or a type the constructor parses itself (an outlier policy's spelling)
    names = " or ".join("None" if m is type(None) else getattr(m, "__name__", str(m)) for m in members)
    raise ValueError(f"{text!r} is not {names}")


def values(built: Callable, params: Mapping[str, str], label: str) -> dict[str, object]:
    """The keyword arguments `params` make for `built`, each converted as annotated; unknown
    keys and unreadable values raise ConfigurationError naming `label` and the accepted keys."""
    accepted = keywords(built)
    hints = _hints(built)
    out: dict[str, object] = {}
    for key, text in params.items():
        if key not in accepted:
            raise ConfigurationError(f"estimator {label}: unknown key {key!r}; accepted keys: "
                                     f"{', '.join(accepted) or '(none)'}")
        try:
            out[key] = convert(text, hints.get(key))
        except ValueError as exc:
            raise ConfigurationError(f"estimator {label}: {key}={text}: {exc}") from None
    return out
