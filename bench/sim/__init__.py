"""The simulated world: a building with floor circles, lamps and sunlit doors (building.py),
and the renderer that shows it to the robot's camera (render.py)."""
