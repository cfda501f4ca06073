"""Occupancy grids, graph search (A* and friends) and path following (numpy only)."""

from planners.errors import PlanningError
from planners.grid import OccupancyGrid
from planners.pursuit import FollowResult, PurePursuit, follow, unicycle_step
from planners.search import HEURISTICS, SEARCHES, SearchResult, astar, bfs, dfs, dijkstra, plan_through
from planners.smoothing import path_length, resample, shortcut, smooth

__all__ = [
    "HEURISTICS",
    "SEARCHES",
    "FollowResult",
    "OccupancyGrid",
    "PlanningError",
    "PurePursuit",
    "SearchResult",
    "astar",
    "bfs",
    "dfs",
    "dijkstra",
    "follow",
    "path_length",
    "plan_through",
    "resample",
    "shortcut",
    "smooth",
    "unicycle_step",
]
