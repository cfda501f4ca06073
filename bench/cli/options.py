"""The options several commands share, and what they describe (estimators, the simulated
scenario, the run cache, the output, how the estimates are measured), the places a command
writes checked writable before it computes anything (`writable`); and the command's own
--version."""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path

import associators

from bench.core.alignment import ALIGNMENTS, DEFAULT_ALIGNMENT
from bench.core.association import GIVEN
from bench.core.engine import SCHEDULER_VARIABLE
from bench.core.errors import ConfigError
from bench.core.metrics import Evaluation
from estimators import registry
from estimators.robust import DEFAULT, DEFAULT_THRESHOLDS, Robust


DISTRIBUTION = "vslam-bench"  # the installed package whose version --version prints


class _Version(argparse.Action):
    """Prints the installed package's version (importlib.metadata) and exits 0; read only when
    asked for, so that a checkout run without being installed still runs every command."""

    def __init__(self, option_strings: list[str], dest: str, help: str | None = None) -> None:
        super().__init__(option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: object,
                 option_string: str | None = None) -> None:
        print(f"{parser.prog} {metadata.version(DISTRIBUTION)}")
        parser.exit()


def version_option(parser: argparse.ArgumentParser) -> None:
    """--version: the command's version, that of the installed package."""
    parser.add_argument("--version", action=_Version, help="print the version of vslam-bench and exit")


def positive_int(text: str, least: int = 1) -> int:
    what = "a positive integer" if least == 1 else f"an integer >= {least}"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
    return value


def count(text: str) -> int:
    """An integer >= 0 (0: none)."""
    return positive_int(text, least=0)


def number(text: str, fits: Callable[[float], bool], not_a_number: str, out_of_range: str) -> float:
    """`text` as a float that `fits`, else the argparse error "<not_a_number>, got 'text'" or
    "<out_of_range>, got text"."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{not_a_number}, got {text!r}") from None
    if not fits(value):
        raise argparse.ArgumentTypeError(f"{out_of_range}, got {text}")
    return value


def positive_float(text: str) -> float:
    return number(text, lambda v: 0 < v < float("inf"), "must be a number > 0", "must be a finite number > 0")


def seconds(text: str) -> float:
    return number(text, lambda v: 0 < v < float("inf"), "must be a number of seconds > 0",
                  "must be a number of seconds > 0")


def distances(text: str) -> tuple[float, ...]:
    """D1,D2,...: distances in metres, each a finite number > 0, in the order given, repeats dropped."""
    values = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be distances in metres > 0 such as 1,5,10, got {text!r}") from None
        if not 0 < value < float("inf"):
            raise argparse.ArgumentTypeError(f"every distance must be a number of metres > 0, got {part.strip()!r} "
                                             f"in {text!r}")
        values.append(value)
    return tuple(dict.fromkeys(values))


def evaluation_options(parser: argparse.ArgumentParser) -> None:
    """--align and --rpe: how the estimates are measured (`evaluation_of`); they apply to runs
    already made, so changing them re-runs nothing."""
    parser.add_argument(
        "--align", choices=ALIGNMENTS, default=DEFAULT_ALIGNMENT,
        help="alignment of each estimate to the reference before its absolute errors (RMSE, max |e_x|, |e_y|, "
             "landmark RMSE): none (default: the estimate as made), first (its first pose put on the reference's) "
             "or se2 (the least-squares rigid fit of the plane, 2-D Umeyama without scale)")
    parser.add_argument(
        "--rpe", type=distances, metavar="D1,D2,...", default=(),
        help="also the relative pose error over these distances in metres along the reference, e.g. 1,5,10: "
             "the RMS translation (m) and rotation (deg) error of the motion between poses that far apart "
             "(evo_rpe --delta D --delta_unit m --pairs_from_reference; no alignment changes it; default: none)")


def evaluation_of(args: argparse.Namespace) -> Evaluation:
    """The `Evaluation` --align and --rpe ask for."""
    return Evaluation(args.align, args.rpe)


PLUGINS_WHEN = "plug-ins run only when asked for: --estimator NAME runs one, --plugins adds them all"


def estimator_option(parser: argparse.ArgumentParser, default: str = "every built-in") -> None:
    """--estimator NAME, repeatable, into args.estimators, and --plugins into args.plugins; `default`
    says what runs without --estimator. Plug-ins join only when asked for (PLUGINS_WHEN), so what
    a command runs by default does not depend on whatever else is installed."""
    parser.add_argument(
        "--estimator", action="append", dest="estimators", metavar="NAME",
        help=f"an estimator to run, built in or an installed plug-in, or a configuration of one: "
             f"NAME[KEY=VALUE,...] with its constructor's keywords, e.g. 'isam2[relinearize_skip=1]' "
             f"(repeatable; default: {default})",
    )
    parser.add_argument(
        "--plugins", action="store_true",
        help="run every installed plug-in as well (`vslam-bench list` shows them); without it a plug-in "
             "runs only when named with --estimator",
    )


def estimator_names(args: argparse.Namespace, default: Sequence[str] | None = None) -> list[str]:
    """The estimators the options ask for: those named by --estimator, else `default` (the
    registry's defaults() if None: every built-in but those run only when named), and with
    --plugins every installed plug-in besides; each checked by the
    registry (a configuration, NAME[KEY=VALUE,...], against its constructor too) and named as
    it is shown and stored (`estimators.registry.configure`)."""
    plugins = registry.plugins() if args.plugins else []
    try:
        names = list(dict.fromkeys(registry.configure(n) for n in [*(args.estimators or default or registry.defaults()),
                                                                   *plugins]))
    except registry.UnknownEstimatorError as exc:
        raise ConfigError(str(exc)) from None
    if not names:
        raise ConfigError("no estimator is available")
    return names


def policy(text: str) -> Robust:
    try:
        return Robust.parse(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def robust_option(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """--robust: the outlier policy every estimator runs under, into args.robust (a Robust; with
    `several`, a list of them, each its own runs)."""
    kinds = ", ".join(f"{k} (k {v:g})" for k, v in DEFAULT_THRESHOLDS.items())
    parser.add_argument(
        "--robust", type=policy, metavar="KIND[:K]", nargs="+" if several else None,
        default=[DEFAULT] if several else DEFAULT,
        help=(f"outlier polic{'ies, each run and reported apart' if several else 'y'}: none, or an M-estimator's "
              f"weight on each observation's whitened residual, {kinds}; K its threshold in sigmas; the same "
              f"for every estimator that takes one (default {DEFAULT}, chosen by measurement: README)"),
    )


def association_option(parser: argparse.ArgumentParser, where: str = "each such row") -> None:
    """--association: given (the data set's ids) or an associator every estimator is fed through
    instead (`bench.core.association`), into args.association."""
    parser.add_argument("--association", type=association_name, default=GIVEN,
                        help="given (default: the data set's ids) or an associator the estimators are fed through "
                             f"instead, the ids kept to score it ({', '.join(associators.available())} or a plug-in); "
                             f"{where} is named ESTIMATOR+ASSOCIATOR")


def association_name(value: str) -> str:
    if value != GIVEN and value not in associators.available():
        raise argparse.ArgumentTypeError(f"unknown associator {value!r}; known: {', '.join([GIVEN, *associators.available()])}")
    return value


def share(text: str) -> float:
    """A share (of the detections, for synthetic clutter): a finite number >= 0."""
    return number(text, lambda v: 0 <= v < float("inf"), "clutter share must be a number >= 0",
                  "clutter share must be a finite number >= 0")


def timeout_option(parser: argparse.ArgumentParser) -> None:
    """--timeout SECONDS: the time limit of each estimator run, into args.timeout (None: none)."""
    parser.add_argument(
        "--timeout", type=seconds, metavar="SECONDS",
        help="time limit of each estimator run: a run still going after SECONDS is killed and fails its "
             "row (\"timed out after SECONDS s\"), the other runs go on; the runs are then made in worker "
             "processes even with one worker (default: no limit, since a long data set may rightly take "
             "hours; Ctrl-C stops any command at once, table2 and sweep keeping their finished runs in "
             "the run cache)",
    )


def report_option(parser: argparse.ArgumentParser, name: str, beside: str = "") -> None:
    """--out: the markdown report a benchmark writes (default results/`name`); `beside` says
    what else goes next to it."""
    parser.add_argument("--out", type=Path, default=Path("results") / name,
                        help=f"the markdown report (default results/{name}){beside}")


def workers_option(parser: argparse.ArgumentParser, help_text: str, cluster: bool = True) -> None:
    """--workers (with `cluster`: the size of the Dask LocalCluster started for the command)
    and, with `cluster`, --scheduler (a Dask cluster running elsewhere instead), into
    args.workers and args.scheduler."""
    parser.add_argument("--workers", type=positive_int, help=help_text)
    if not cluster:
        return
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help=f"run on the Dask cluster of this scheduler, e.g. tcp://10.0.0.5:8786, instead of "
                             f"worker processes started here (default: ${SCHEDULER_VARIABLE} if set); its workers "
                             "need this package installed, no shared disk")


def workers_of(args: argparse.Namespace) -> int:
    """--workers, or one per CPU."""
    return args.workers or os.cpu_count() or 1


def out_of(args: argparse.Namespace, default: Path | None = None) -> Path:
    """Where the command writes its results: --out, else `default` (for a command whose default
    depends on its input or mode), checked writable."""
    return writable(args.out if args.out is not None else default, "--out")


def writable(path: Path, option: str) -> Path:
    """`path` (a directory or a file, existing or to be made with its folders), once it is sure
    that the command can write there: a file is created and removed in the directory it is or
    will be made in, an existing file is opened for writing. Checked before any computing, so a
    read-only place is one line now rather than a traceback after all the work: else a
    ConfigError naming the path and the option `option` that chose it."""
    folder = path if path.is_dir() else path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        tempfile.TemporaryFile(dir=folder).close()
        if path.is_file():
            open(path, "ab").close()
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write there ({exc.strerror or exc}); "
                          f"give {option} a place you can write") from None
    return path
