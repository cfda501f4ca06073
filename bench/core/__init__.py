"""The bottom floor: the data set container and the feeding of it (dataset), running estimators
and collecting their results (runner, jobs, run cache), metrics, errors, timing, the machine line,
progress and the colours every figure and recording shares. Imports nothing else of bench."""
