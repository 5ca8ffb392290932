"""``pilotfmu`` command line (top of the package graph: may import every other package).

Each subcommand is a small function that parses its options into the
library's settings objects and calls the library; errors in user input are
reported as one line on stderr with exit status 2.
"""
from __future__ import annotations

import argparse
import logging
import sys
from typing import List, Optional

from fmu_src.packaging.c_compiler import CompilerNotFoundError
from fmu_src.packaging.native_front import NativeFrontWarning
from fmu_src.params import ParameterError, PilotfmuDeprecationWarning

__all__ = ["main"]

log = logging.getLogger("pilotfmu")

EPILOG = """examples:
  pilotfmu demo                                  # build FMUs, run a bounce case, print margins
  pilotfmu linearize --what pilot --pilot 2dof --pilot-preset aresi-10pct --json
  pilotfmu bode --what pilot --pilot 2dof --pilot-preset aresi-10pct --out build/b2p.png
  pilotfmu linearize --what vehicle --vehicle puma --json
  pilotfmu build                                 # writes build/fmus/*.fmu (2dof aresi-10pct, puma)
  pilotfmu build --pilot 1dof --vehicle bo105 --out build/fmus-bo105
  pilotfmu margins --pilot 2dof --pilot-preset aresi-10pct --vehicle puma --json
  pilotfmu bounce --gearing 0.5 --duration 10 --out build/bounce
  pilotfmu export-rom --pilot 2dof --pilot-preset aresi-10pct --format fmu --out build/roms/PilotRom.fmu
  pilotfmu export-rom --format fmu --fmi-version 3 --out build/roms3/PilotRom.fmu
  pilotfmu export-ssp --gearing 0.3 --out build/BounceLoop.ssp   # the bounce loop as SSP 1.0
  pilotfmu bounce --ssp build/BounceLoop.ssp --out build/bounce-ssp
  pilotfmu check build/fmus/*.fmu
  pilotfmu identify --pilot 2dof --frf meas.csv --json --plot fit.png --save-preset mine.toml
  pilotfmu nonlinearity --pilot geometric --freq 2 --amplitudes 0.3g,0.6g,0.9g --plot nl.png --json
  pilotfmu body --subject age=34,gender=male,stature=1.783,mass=84 --json --plot am.png
  pilotfmu sweep --vary gearing=0.1:1.0:46 --vary actuator_tau=0:0.05:11 --vary delay=0:0.04:5 --vehicle puma
  pilotfmu population --pilot 2dof --n 1000 --vehicle puma --out build/pop
  pilotfmu sensitivity --vary pilot.m_D=33:50 --vary actuator_tau=0:0.05 --vary delay=0:0.08 --out build/sens
  pilotfmu mitigate --device all --pilot upper-body --n 1000 --vehicle puma --out build/mit
"""


#: Exit status of a usage error (a bad option value, a missing argument) of every command but those
#: whose exit status counts problems (``check``: :data:`couplings.cli.check.EXIT_USAGE`).
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """One line for a usage error (``pilotfmu sweep: error: argument --n: ...``), no usage block; the exit
    status is the parser's ``usage_exit`` (set by commands whose exit status counts problems)."""

    usage_exit = EXIT_USAGE

    def error(self, message):
        self.exit(self.usage_exit, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# ----------------------------------------------------------------------------
def build_parser(command: Optional[str] = None) -> argparse.ArgumentParser:
    """The ``pilotfmu`` parser; ``command`` given (a name of :data:`COMMANDS`): only its module's
    subcommands are registered, so a run imports that command group alone (``--help`` and an
    unknown name get every command)."""
    parser = _Parser(
        prog="pilotfmu", description="Rotorcraft-pilot coupling (collective bounce) analysis with FMUs.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    if command in COMMANDS and _EXTRA_COMMANDS == [_register_command_modules]:
        _register_command_modules(sub, (COMMANDS[command],))
        return parser
    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


#: Modules of this package that contribute subcommands, in ``--help`` order; each defines
#: ``register(subparsers)``.  A new command group is a new module here plus its commands in
#: :data:`COMMANDS` (``tests/test_cli_dispatch.py`` checks the two agree).
_COMMAND_MODULES = ("linear", "study", "body", "rom", "ssp", "check", "identify", "nonlinearity", "sweep",
                    "mitigate")

#: Subcommand -> the module of :data:`_COMMAND_MODULES` that registers it.  A run imports only that
#: module (issue 27: importing every command group cost a population 0.5 s of serial start).
COMMANDS = {"bode": "linear", "linearize": "linear", "bounce": "study", "build": "study", "demo": "study",
            "margins": "study", "body": "body", "export-rom": "rom", "export-ssp": "ssp", "check": "check",
            "identify": "identify", "nonlinearity": "nonlinearity", "population": "sweep",
            "sensitivity": "sweep", "sweep": "sweep", "mitigate": "mitigate"}


def _register_command_modules(sub, modules=_COMMAND_MODULES) -> None:
    import importlib
    for name in modules:
        try:
            module = importlib.import_module(f"couplings.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"couplings.cli.{name}":
                raise
            continue
        module.register(sub)


def command_of(argv: List[str]) -> Optional[str]:
    """The subcommand named in ``argv`` (the first word after the global options), or None."""
    for word in argv:
        if word in ("-v", "--verbose"):
            continue
        return word if not word.startswith("-") else None
    return None


_EXTRA_COMMANDS = [_register_command_modules]


def main(argv: Optional[List[str]] = None) -> int:
    import warnings
    with warnings.catch_warnings():
        # 0.1.0 spellings still work in 0.2.x: say so on stderr, one line each.
        warnings.simplefilter("always", PilotfmuDeprecationWarning)
        shown = warnings.showwarning

        def _show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, PilotfmuDeprecationWarning):
                print(f"pilotfmu: deprecated: {message}", file=sys.stderr)
            elif issubclass(category, NativeFrontWarning):
                print(f"pilotfmu: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, filename, lineno, file, line)
        warnings.showwarning = _show
        return _main(argv)


def _main(argv: Optional[List[str]]) -> int:
    parser = build_parser(command_of(sys.argv[1:] if argv is None else list(argv)))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (already on stderr): its status, as for the commands' errors
        if exc.code in (0, None):  # --help
            raise
        return exc.code
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:  # Ctrl-C: one line, exit 130 (128 + SIGINT), no traceback
        print(f"pilotfmu {args.command}: {_interrupted_line(exc)}", file=sys.stderr)
        return 130
    except (ParameterError, ValueError, FileNotFoundError, CompilerNotFoundError) as exc:
        print(f"pilotfmu {args.command}: error: {exc}", file=sys.stderr)
        return getattr(args, "usage_exit", EXIT_USAGE)
    except BrokenPipeError:  # output piped into head & co.
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # an unreadable input or unwritable output: name the path
        where = f"'{exc.filename}'" if exc.filename else "a file"
        what = exc.strerror or str(exc)
        if isinstance(exc, (FileExistsError, NotADirectoryError)) and exc.filename:
            what = "a path component is a file, not a directory"
        print(f"pilotfmu {args.command}: error: cannot access {where}: {what}", file=sys.stderr)
        return getattr(args, "usage_exit", EXIT_USAGE)
    except Exception as exc:  # noqa: BLE001 - typed harness failures: one line, exit 1
        from couplings.cosim.master import AlgebraicLoopError
        from couplings.cosim.fmu_io import FmiCallError, FmuLoadError
        if isinstance(exc, (FmiCallError, FmuLoadError, AlgebraicLoopError)):
            partial = getattr(exc, "partial_csv", None)
            tail = f"\n  (the rows up to the failure are in {partial})" if partial else ""
            print(f"pilotfmu {args.command}: error: {exc}{tail}", file=sys.stderr)
            return 1
        raise


def _interrupted_line(exc: KeyboardInterrupt) -> str:
    """The chunked runs say how far they got (couplings.batch.runner.RunInterrupted); others what they wrote."""
    if str(exc).startswith("interrupted after"):
        return str(exc)
    from fmu_src.atomic import written_paths
    count, last = written_paths()
    if not count:
        return "interrupted; nothing was written"
    more = f" (and {count - len(last)} earlier files)" if count > len(last) else ""
    return "interrupted; written: " + ", ".join(str(p) for p in last) + more


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
