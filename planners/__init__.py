"""Occupancy grids, graph search (A* and friends) and path following (numpy only)."""
