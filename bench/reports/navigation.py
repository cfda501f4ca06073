"""Closed-loop navigation results as files a user keeps: results/navigation.md (one row per
estimator), navigation.json (the same numbers) and figures/navigation.png (walls, goals and
each estimator's true and estimated paths). Presentation only: the numbers come from
`bench.experiments.navigation`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bench.core.machine import machine_line
from bench.core.style import WALLS, floats, mpl_colour
from bench.experiments.navigation import GOAL_TOLERANCE, REPLAN_EVERY, REPLAN_OFFSET, NavigationResult, Tour
from bench.reports.figures import labelled
from bench.reports.files import save_figure
from bench.frontend.scenario import Scenario

HEADINGS = ("estimator", "outlier policy", "goals reached", "mean reach error m", "max reach error m", "collisions",
            "driven m", "optimal m", "ratio", "steps", "seconds", "estimator s", "status")


def summary(r: NavigationResult) -> dict:
    """One result's numbers (null where there is none, e.g. no goal reached)."""
    errors = r.reach_errors
    return {
        "estimator": r.name,
        "robust": r.robust,
        "goals": r.goals,
        "reached": r.reached,
        "reach_errors_m": [round(float(e), 4) for e in errors],
        "mean_reach_error_m": float(np.mean(errors)) if len(errors) else None,
        "max_reach_error_m": float(np.max(errors)) if len(errors) else None,
        "collision_steps": r.collisions,
        "collision_episodes": r.collision_episodes,
        "driven_m": r.driven,
        "optimal_m": r.optimal,
        "ratio": r.ratio if r.optimal > 0 else None,
        "steps": r.steps,
        "seconds": r.seconds,
        "estimator_seconds": r.estimator_seconds,
        "error": r.error,
    }


def _f(value: float | None, fmt: str) -> str:
    return "n/a" if value is None else format(value, fmt)


def _row(r: NavigationResult) -> str:
    s = summary(r)
    status = "ok" if r.ok else "failed: " + " ".join(r.error.split()).replace("|", "\\|")
    cells = [r.name, r.robust, f"{r.reached}/{r.goals}", _f(s["mean_reach_error_m"], ".3f"),
             _f(s["max_reach_error_m"], ".3f"), f"{r.collisions} ({r.collision_episodes} episodes)",
             f"{r.driven:.1f}", f"{r.optimal:.1f}", _f(s["ratio"], ".3f"), str(r.steps),
             f"{r.seconds:.1f}", f"{r.estimator_seconds:.1f}", status]
    return "| " + " | ".join(cells) + " |"


def _goals_text(tour: Tour) -> str:
    return " ".join(f"({x:g}, {y:g})" for x, y in tour.goals)


def markdown(results: tuple[NavigationResult, ...], tour: Tour, scenario: Scenario, command: str,
             seed: int) -> str:
    x, y, th = tour.start
    lines = [
        "# Closed-loop navigation (the paper's fifth phase)",
        "",
        f"- command: `{command}`",
        f"- machine: {machine_line()}",
        f"- seed: {seed}; light: {scenario.light:g}; light filter: {'on' if scenario.use_filter else 'off'}",
        f"- start ({x:g}, {y:g}, {th:.3f} rad); goals in order: {_goals_text(tour)}",
        "- the robot steers (pure pursuit) on the estimated pose; a goal is reached when the "
        f"estimate is within {GOAL_TOLERANCE} m of it; the reach error is the TRUE distance then",
        "- plans: A* on the grid inflated by the robot's radius, from the estimate, at each goal, "
        f"every {REPLAN_EVERY} steps and when the estimate strays {REPLAN_OFFSET} m from the plan",
        "- collisions: steps whose true centre lies inside a wall (un-inflated grid), and their "
        "distinct episodes; optimal: the A* length from the true start through the goals",
        "- seconds (one run, wall clock, on a shared machine): the whole loop (rendering, light "
        "filter, detection, planning, estimator); "
        "estimator s: inside reset/predict/update/pose",
        "",
        "| " + " | ".join(HEADINGS) + " |",
        "|" + "|".join("---" for _ in HEADINGS) + "|",
    ]
    lines += [_row(r) for r in results]
    return "\n".join(lines) + "\n"


def figure(results: tuple[NavigationResult, ...], tour: Tour, walls: np.ndarray, path: Path) -> Path:
    """Walls, goals, and each estimator's true (solid) and estimated (dotted) path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 7.5))
    for seg in walls:
        ax.plot(seg[:, 0], seg[:, 1], color=floats(WALLS), lw=0.6)
    for r in results:
        colour = mpl_colour(r.name)
        ax.plot(r.true_path[:, 0], r.true_path[:, 1], color=colour, lw=1.0, label=f"{r.name} (true)")
        ax.plot(r.estimated_path[:, 0], r.estimated_path[:, 1], color=colour, lw=0.8, ls=":")
    ax.plot(*tour.start[:2], "k^", ms=8, label="start")
    ax.plot(tour.goals[:, 0], tour.goals[:, 1], "r*", ms=12, ls="none", label="goals")
    for i, (gx, gy) in enumerate(tour.goals, start=1):
        ax.annotate(str(i), (gx, gy), textcoords="offset points", xytext=(6, 6))
    ax.set_aspect("equal")
    labelled(ax, "x (m)", "y (m)", "Closed-loop navigation: true paths (solid), estimates (dotted)")
    return save_figure(fig, path)


def write_navigation(results: tuple[NavigationResult, ...], tour: Tour, scenario: Scenario, out: Path,
                     command: str, seed: int) -> list[Path]:
    """navigation.md, navigation.json and figures/navigation.png under out."""
    out.mkdir(parents=True, exist_ok=True)
    md = out / "navigation.md"
    md.write_text(markdown(results, tour, scenario, command, seed))
    data = {
        "command": command,
        "machine": machine_line(),
        "seed": seed,
        "light": scenario.light,
        "light_filter": scenario.use_filter,
        "start": tour.start.tolist(),
        "goals": tour.goals.tolist(),
        "results": [summary(r) for r in results],
    }
    js = out / "navigation.json"
    js.write_text(json.dumps(data, indent=2) + "\n")
    png = figure(results, tour, scenario.building.walls, out / "figures" / "navigation.png")
    return [md, js, png]
