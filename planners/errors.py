"""The one error the planners raise on purpose: a query that cannot be planned as asked."""

from __future__ import annotations


class PlanningError(ValueError):
    """A start or goal outside the grid or inside an obstacle, an unreachable goal, a bad path.

    The message names the point in the world, its cell (row, col) and, for a route, the leg."""
