"""The camera front-end: a rendered frame through the light filter and the circle detector to
observations (stream: the frame pipeline, the stream of a whole route and its cache), the frame
record a recording shows, and the simulated scenario as Monte Carlo data sets (scenario)."""
