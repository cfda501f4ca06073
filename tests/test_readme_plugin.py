"""The README's "Your own estimator" section is enough to write a conformant plug-in: its code
block passes `check_estimator` as it stands, the same code with one demanded behaviour taken out
fails with the check that demands it, its entry point names the class it defines, and the
section states every Protocol method with the Protocol's own signature and names every check."""

from __future__ import annotations

import ast
import inspect
import re
import tomllib
import types
from pathlib import Path

import pytest

from bench.core.runner import covariance_every
from estimators import ENTRY_POINT_GROUP
from estimators.protocol import Estimator
from estimators.testing import CHECKS, PROTOCOL_METHODS, ConformanceError, check_estimator

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
SECTION = README.split("### Your own estimator\n", 1)[1].split("\n## ", 1)[0]


def _blocks(language: str) -> list[str]:
    """The section's fenced code blocks in `language`, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```$", SECTION, flags=re.S | re.M)


def _plugin_source() -> str:
    """The one Python block of the section that defines a class: the plug-in."""
    (source,) = [b for b in _blocks("python") if re.search(r"^class \w+", b, flags=re.M)]
    return source


def _load(source: str) -> type:
    """Execute `source` as a module of its own; the class it defines."""
    module = types.ModuleType("readme_plugin")
    exec(compile(source, "README.md (Your own estimator)", "exec"), module.__dict__)
    (cls,) = [v for v in vars(module).values() if inspect.isclass(v) and v.__module__ == module.__name__]
    return cls


def _without_guards(source: str) -> str:
    """`source` with every `if ...: raise ...` guard taken out (its input checks removed)."""
    tree = ast.parse(source)

    class Strip(ast.NodeTransformer):
        def visit_If(self, node: ast.If) -> ast.AST | None:
            if len(node.body) == 1 and isinstance(node.body[0], ast.Raise) and not node.orelse:
                return None
            return self.generic_visit(node)

    stripped = ast.unparse(Strip().visit(tree))
    assert stripped != ast.unparse(ast.parse(source)), "the README plug-in has no input guard to remove"
    return stripped


def _failures(cls: type) -> dict[str, str]:
    with pytest.raises(ConformanceError) as caught:
        check_estimator(cls)
    return caught.value.failures


def test_the_readme_plugin_passes_every_check():
    plugin = _load(_plugin_source())
    check_estimator(plugin)
    assert isinstance(plugin(), Estimator)
    assert covariance_every(plugin()) == 1, "the README plug-in says it declares cheap_pose_covariance"


def test_the_readme_plugin_without_its_input_checks_fails_check_invalid_input():
    failures = _failures(_load(_without_guards(_plugin_source())))
    assert list(failures) == ["check_invalid_input"]
    assert failures["check_invalid_input"].startswith("raised AttributeError")


def test_the_readme_plugin_keeping_each_first_sight_fails_check_reobservation():
    plugin = _load(_plugin_source())

    class FirstSightOnly(plugin):  # the same code, its refinement on re-observation taken out
        def update(self, observations):
            super().update([obs for obs in observations if getattr(obs, "landmark", None) not in self._landmarks])

    failures = _failures(FirstSightOnly)
    assert list(failures) == ["check_reobservation"]
    assert failures["check_reobservation"].startswith("landmark covariance did not shrink on a second sight")


def test_the_entry_point_names_the_readme_plugin():
    (toml,) = _blocks("toml")
    points = tomllib.loads(toml)["project"]["entry-points"][ENTRY_POINT_GROUP]
    (target,) = points.values()
    module, _, attr = target.partition(":")
    assert attr == _load(_plugin_source()).__name__
    assert f"{module.replace('.', '/')}.py" in _plugin_source(), "the block should say which file it is"


def _signature(name: str) -> str:
    """`name(arg: type, ...) -> type` as the Protocol declares it (annotations as written)."""
    sig = inspect.signature(getattr(Estimator, name))
    args = ", ".join(f"{p.name}: {p.annotation}" for p in list(sig.parameters.values())[1:])
    return f"{name}({args}) -> {sig.return_annotation}"


def test_the_section_states_every_protocol_method_and_every_check():
    missing = [_signature(m) for m in PROTOCOL_METHODS if f"`{_signature(m)}`" not in SECTION]
    assert not missing, f"Protocol signatures not in the README's plug-in section: {missing}"
    unnamed = [c.__name__ for c in CHECKS if f"`{c.__name__}`" not in SECTION]
    assert not unnamed, f"checks of check_estimator not described in the README: {unnamed}"
    assert "cheap_pose_covariance" in SECTION
