"""The harness: data sets, simulated world, camera front-end, runner, metrics, reports, Rerun
recordings and the command line. It imports `estimators`, `filters` and `planners`; they never
import it."""
