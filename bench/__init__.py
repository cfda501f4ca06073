"""The harness, in floors that follow the data (an import only points down; the contracts are
in pyproject.toml):

    cli/          the command line: one module per command, the shared options, the error boundary
    reports/      markdown, csv, json and figures from experiment results
    recordings/   Rerun recordings of runs, Table 2 and drives
    experiments/  table2, sweep, navigation, filter / front-end / planning evaluation, perf:
                  each computes and returns a typed result
    frontend/     frames -> light filter -> circles -> observations; the stream and its cache;
                  the simulated scenario as data sets
    sim/          the simulated world: building, camera, renderer, route
    data/         data sets from files: DLR, Victoria Park, TUM trajectories
    core/         the data set container, runner, jobs, run cache, metrics, errors, machine, style

It imports `estimators`, `filters` and `planners`; they never import it nor each other."""
