"""The ``gimbal-rs`` command line: run the study set or scenario files, list and show scenarios.

``gimbal-rs run`` with no arguments runs the built-in study set (the report's studies and the ones
it could not do) and writes figures, animations, data and ``summary.md`` into one folder
(``./gimbal-rs-out`` unless ``--out`` says otherwise).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence

from .errors import GimbalError

__all__ = ["main", "build_parser", "DEFAULT_OUT"]

_TERMINATED = 128 + signal.SIGTERM

#: The default output folder of ``gimbal-rs run``.
DEFAULT_OUT = "gimbal-rs-out"

_EPILOG = """examples:
  gimbal-rs run                          # the built-in study set into ./gimbal-rs-out
  gimbal-rs run balance --out balance-out
  gimbal-rs run my_scenario.toml --t-end 1
  gimbal-rs list
  gimbal-rs show handheld > my_handheld.toml
  gimbal-rs check my_handheld.toml
  gimbal-rs montecarlo mc_balanced_vs_unbalanced --n 200 --out mc-out
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (sub-commands run, list, show, check and montecarlo)."""
    from . import scenario

    parser = argparse.ArgumentParser(
        prog="gimbal-rs",
        description="Dynamics of a 2.5-axis hand-held camera gimbal: run studies, write figures.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    run = sub.add_parser(
        "run",
        help="run scenarios and write their figures, animations, data and summary",
        description="Run scenarios (shipped names or TOML files; none = the built-in study set: "
        f"{', '.join(scenario.BUILTIN_STUDY)}) and write one output folder.",
    )
    run.add_argument(
        "scenarios",
        nargs="*",
        metavar="SCENARIO_OR_FILE",
        help="shipped scenario name or path to a .toml file",
    )
    run.add_argument(
        "-o",
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output folder (default: ./{DEFAULT_OUT})",
    )
    run.add_argument(
        "--t-end",
        type=float,
        default=None,
        metavar="SECONDS",
        help="shorten every run to this duration (quick looks, tests)",
    )
    run.add_argument(
        "--frames",
        type=_frames,
        default=None,
        metavar="N",
        help="animation frames (overrides the scenarios' [output] frames)",
    )
    run.add_argument("--no-animation", action="store_true", help="skip animations and stills")
    run.add_argument(
        "--force",
        action="store_true",
        help="replace an output folder that holds other scenarios' output",
    )
    run.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    run.set_defaults(func=_cmd_run)

    lst = sub.add_parser("list", help="list the shipped scenarios and Monte Carlo studies")
    lst.set_defaults(func=_cmd_list)

    show = sub.add_parser(
        "show", help="print a shipped scenario's or Monte Carlo study's TOML (a template to edit)"
    )
    show.add_argument("name", metavar="NAME", help="shipped scenario or study name")
    show.add_argument(
        "--resolved",
        action="store_true",
        help="print the fully resolved form (every variant spelled out, radians)",
    )
    show.set_defaults(func=_cmd_show)

    check = sub.add_parser(
        "check", help="validate scenario or Monte Carlo study files without running them"
    )
    check.add_argument("scenarios", nargs="+", metavar="SCENARIO_OR_FILE")
    check.set_defaults(func=_cmd_check)

    tune = sub.add_parser(
        "tune", help="auto-tune a scenario's attitude controller from a tune file's [tune] table"
    )
    tune.add_argument("file", metavar="FILE")
    tune.add_argument("--quiet", action="store_true", help="no progress bar")
    tune.set_defaults(func=_cmd_tune)

    from . import montecarlo_cli

    montecarlo_cli.add_parser(sub)
    return parser


def _frames(text: str) -> int:
    """``--frames``: what a scenario's ``[output] frames`` may be, by the package's one rule of
    counts (:func:`gimbal_rs._validate.count`, 2 to MAX_FRAMES) applied to the number the text
    spells (``4``, ``4.0``, ``1e3``); argparse's error keeps the rule's words."""
    from ._validate import count
    from .studies.objects import MAX_FRAMES

    value: object = text
    for parse in (int, float):
        try:
            value = parse(text)
            break
        except ValueError:
            pass
    try:
        return count("--frames", value, lo=2, hi=MAX_FRAMES)
    except GimbalError as e:
        # argparse names the option: the rule's "expected ..." without its "= VALUE" echo and
        # the Python type (on a command line every value is text), then the text given.
        expected = str(e).split(": ", 1)[1].split(", not ")[0]
        raise argparse.ArgumentTypeError(f"{expected}, got {text!r}") from None


def _cmd_run(args: argparse.Namespace) -> int:
    from . import scenario

    names = args.scenarios or list(scenario.BUILTIN_STUDY)
    scenarios = [scenario.load(n) for n in names]  # validate everything before running
    if args.t_end is not None or args.frames is not None:
        scenarios = [s.with_horizon(args.t_end, args.frames) for s in scenarios]
    progress = None if args.quiet else _progress
    t0 = time.perf_counter()
    # An earlier gimbal-rs output folder of the same scenarios is replaced (only once everything
    # succeeded); one holding other scenarios' output only with --force; any other non-empty
    # folder is refused.
    scenario.run_study(
        scenarios,
        args.out,
        animate=not args.no_animation,
        overwrite=True,
        force=args.force,
        progress=progress,
    )
    if not args.quiet:
        _progress(
            f"wrote {args.out}/ (summary.md, {len(scenarios)} scenario folder"
            f"{'s' if len(scenarios) != 1 else ''}) in {time.perf_counter() - t0:.1f} s"
        )
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from . import montecarlo_cli, scenario

    scenarios = scenario.builtin_names()
    studies = montecarlo_cli.builtin_names()
    width = max(map(len, scenarios + studies))
    for n in scenarios:
        s = scenario.load(n)
        k = len(s.variants)
        print(f"{n:<{width}}  {k} variant{'s' if k != 1 else ' '}  {s.title}")
    for n in studies:
        c = montecarlo_cli.load_config(n)
        k = len(c.designs)
        print(
            f"{n:<{width}}  {k} design{'s' if k != 1 else ' '}   {c.title or c.name}  "
            f"(Monte Carlo: gimbal-rs montecarlo {n})"
        )
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from . import scenario
    from .studies import catalog

    if args.name in catalog.builtin_names(catalog.MONTECARLO) and (
        args.name not in scenario.builtin_names()
    ):
        if args.resolved:
            raise GimbalError(
                f"{args.name} is a Monte Carlo study; --resolved is for scenarios "
                f"(gimbal-rs show {args.name} prints the study file)"
            )
        print(catalog.builtin_text(args.name, catalog.MONTECARLO), end="")
    elif args.resolved:
        print(scenario.to_toml(scenario.load(args.name).resolved()), end="")
    else:
        print(scenario.builtin_text(args.name), end="")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    """Validate every file named (each one's error on its own line); 1 if any is invalid."""
    from . import montecarlo_cli, scenario

    failed = 0
    for n in args.scenarios:
        try:
            if _is_montecarlo(n):
                k = len(montecarlo_cli.load_config(n).designs)
                print(f"{n}: ok (Monte Carlo study, {k} design{'s' if k != 1 else ''})")
            else:
                k = len(scenario.load(n).variants)
                print(f"{n}: ok ({k} variant{'s' if k != 1 else ''})")
        except GimbalError as e:
            print(f"gimbal-rs check: error: {e}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


def _cmd_tune(args: argparse.Namespace) -> int:
    """Tune (gimbal_rs.control.tune) and print the comparison on fresh hands (markdown)."""
    from .control.tune import load_tune, tune

    params, motors, controller, kwargs = load_tune(args.file)
    print(tune(params, motors, controller, progress=not args.quiet, **kwargs).markdown())
    return 0


def _is_montecarlo(name: str) -> bool:
    """A shipped Monte Carlo study's name, or a file holding ``[[design]]`` tables."""
    from . import scenario
    from .studies import catalog, schema

    if name in scenario.builtin_names():
        return False
    if name in catalog.builtin_names(catalog.MONTECARLO):
        return True
    try:
        c = catalog.find(name)
    except schema.ScenarioError:
        return False  # scenario.load reports it
    try:
        doc = schema.parse(c.text, c.source)
    except schema.ScenarioError:
        return False
    return "design" in doc and "variant" not in doc


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gimbal-rs`` console script; returns the exit status.

    0 on success, 1 when a scenario is invalid, a run fails or its results would not fit in
    memory (the reason on stderr), 2 for command-line usage errors, 130 when interrupted
    (Ctrl-C), 143 when terminated (SIGTERM); a failed run leaves no output folder behind. After
    Ctrl-C or SIGTERM, ``montecarlo`` writes the samples done so far; ``run`` writes nothing if
    its simulations had not all finished, and once they have, it completes their folder first.
    """
    try:  # Ctrl-C while the parser imports the package's commands: nothing has run yet
        parser = build_parser()
    except KeyboardInterrupt:
        print("gimbal-rs: interrupted", file=sys.stderr)
        return 130
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        return int(args.func(args))
    except GimbalError as e:
        print(f"gimbal-rs {args.command}: error: {e}", file=sys.stderr)
        return 1
    except MemoryError as e:  # e.g. a Monte Carlo batch too large to allocate: says what to do
        print(f"gimbal-rs {args.command}: error: {e or 'out of memory'}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"gimbal-rs {args.command}: interrupted", file=sys.stderr)
        return 130
    except SystemExit as e:  # SIGTERM during a run (see gimbal_rs.studies.folder)
        if e.code != _TERMINATED:
            raise
        print(f"gimbal-rs {args.command}: terminated", file=sys.stderr)
        return _TERMINATED
    except BrokenPipeError:  # e.g. `gimbal-rs show x | head`
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
