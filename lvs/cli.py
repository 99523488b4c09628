"""The ``lvs`` command line: one parser, one error boundary.

Each subcommand lives in its own module of :mod:`lvs.commands` with a one-line
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``. Errors that a user can
cause (bad arguments, bad files, unreachable targets, lost features) end as one line on
standard error and exit status 2; any other exception is a bug and also ends as one line,
``lvs CMD: internal error (...)``, with exit status 3; set ``LVS_DEBUG=1`` to see the
traceback instead. The contract (commands, exit statuses, ``metrics.json`` keys) is written
down in docs/architecture.md.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from importlib.metadata import PackageNotFoundError, version

# Subcommands in the order ``lvs --help`` lists them: name -> module in lvs.commands.
COMMANDS = {
    "servo": "servo",
    "replay": "replay",
    "record": "record",
    "calibrate": "calibrate",
    "convert": "convert",
    "track": "track",
    "calibrate-camera": "calibrate_camera",
    "analyze": "analyze",
    "learn": "learn",
    "sweep": "sweep",
    "bench": "bench",
    "experiment": "experiment",
}


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line: ``lvs servo: error: ...``."""

    def error(self, message: str):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The full ``lvs`` parser with every subcommand."""
    parser = _Parser(prog="lvs", description="Linear Visual Servoing on a binocular "
                     "PyBullet hand-eye system (Mitsuda et al.).")
    try:
        v = version("binocular-lvs")
    except PackageNotFoundError:  # running from a source tree
        v = "source"
    parser.add_argument("--version", action="version", version=f"binocular-lvs {v}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    parser.commands = {}  # name -> its parser, for the usage errors of its own options
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"lvs.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
        parser.commands[name] = p
    return parser


def _glue_negative_values(argv: list[str]) -> list[str]:
    """``--start -300,0,200`` -> ``--start=-300,0,200``: argparse would take the value,
    which starts with a minus sign, for an option."""
    out: list[str] = []
    for tok in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and re.match(r"^-[\d.]", tok):
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lvs`` console script; returns the exit status."""
    parser = build_parser()
    args, extra = parser.parse_known_args(_glue_negative_values(sys.argv[1:] if argv is None else list(argv)))
    if extra:  # named by the command's parser: its --help lists the options it has
        parser.commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:  # e.g. `lvs ... --json | head`
        return 0
    except KeyboardInterrupt:
        print(f"lvs {args.command}: interrupted; {KEPT.get(args.command, KEPT[None])}", file=sys.stderr)
        return 130
    except BaseException as exc:  # the one error boundary: one line, never a traceback
        if interrupted(exc) and not isinstance(exc, SystemExit):
            # Ctrl-C while compiled (numba) code ran: CPython reports the KeyboardInterrupt the
            # signal handler set as the cause of a SystemError ("returned a result with an
            # exception set"); it is the same interruption
            print(f"lvs {args.command}: interrupted; {KEPT.get(args.command, KEPT[None])}",
                  file=sys.stderr)
            return 130
        if isinstance(exc, SystemExit) or os.environ.get("LVS_DEBUG"):
            raise
        print(error_line(args.command, exc), file=sys.stderr)
        return 2 if is_user_error(exc) else 3


#: What an interrupted command keeps, as its Ctrl-C line says.
KEPT = {None: "what was written so far is kept (a run log's header says complete: false)",
        "sweep": "episodes.csv keeps every finished episode; the same command runs the others",
        "learn": "every finished episode is kept; the same command resumes after the last",
        "experiment": "the finished sweeps are kept; the same command resumes"}


def interrupted(exc: BaseException | None) -> bool:
    """Whether a KeyboardInterrupt is ``exc`` or among its causes and contexts."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def is_user_error(exc: BaseException) -> bool:
    """Errors a user can cause and fix: bad values (``ValueError`` and the package's typed
    errors deriving from it), files (``OSError``), lost features and refused servo inputs.
    Anything else (``TypeError``, ``KeyError``, ...) is a bug of the program."""
    from lvs.servo.task import ServoError  # import cost: see lvs.commands
    from lvs.vision.segment import FeatureLostError  # import cost: see lvs.commands

    return isinstance(exc, (ValueError, OSError, FeatureLostError, ServoError))


def error_line(command: str, exc: BaseException) -> str:
    """The one stderr line for an exception: ``lvs CMD: error: ...`` for a user error,
    ``lvs CMD: internal error (Type: ...)`` with the way to the traceback for a bug."""
    text = " ".join(str(exc).split())
    if isinstance(exc, OSError) and exc.strerror and exc.filename:  # an OS call failed on a path
        text = f"{exc.filename}: {exc.strerror}; " + (
            "check the path" if isinstance(exc, FileNotFoundError) else
            "check that you may read and write there" if isinstance(exc, PermissionError) else
            "check the path and that you may write there")
    if is_user_error(exc):
        return f"lvs {command}: error: {text or type(exc).__name__}"
    if isinstance(exc, MemoryError):
        return f"lvs {command}: error: out of memory; use smaller images, grids or runs"
    return (f"lvs {command}: internal error ({type(exc).__name__}: {text[:200] or 'no message'}); "
            "this is a bug, please report it; set LVS_DEBUG=1 for the traceback")


if __name__ == "__main__":
    sys.exit(main())
