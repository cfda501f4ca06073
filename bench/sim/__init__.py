"""The simulated world: a building with floor circles, lamps and sunlit doors (building), the
robot's camera (camera), the renderer that shows the building to it (render) and the route driven
through it (route)."""
