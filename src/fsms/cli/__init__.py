"""Command line: a thin typer shell over the public API, one module per command group.

Every command parses its options (the shared ones from :mod:`fsms.cli.options`), calls one
public function, and prints a table, or JSON with ``--json``. :func:`main` reports what the
user can fix (an :class:`fsms.errors.FsmsError`, a usage error, a file the OS refused) in one
line with exit code 2, and anything else as an internal error, exit code 1, with the
traceback under ``--debug`` or ``FSMS_DEBUG=1``.

Importing this package loads typer and nothing heavy: the commands import the domain
modules when they run, so ``fsms --help`` and ``fsms --version`` stay fast.
"""

from __future__ import annotations

import os
import sys
import traceback
import warnings
from typing import Annotated

import typer

try:  # recent typer vendors its own copy of click
    from typer._click import exceptions as _cx
except ImportError:  # pragma: no cover - older typer uses click itself
    from click import exceptions as _cx

from .._version import __version__
from ..errors import FsmsError
from . import control, identify, model, move, move_map, report, rt, simulate
from .options import DEFAULT_RIG, UserError

__all__ = ["UserError", "app", "main"]

# One BLAS thread unless the user asks for more (importing this package loads no NumPy, so
# this holds for every command): fsms's matrices are small, where threaded BLAS gains
# nothing, and on a loaded 2-core machine its threads contend and stall (docs/decisions.md,
# PERF1)
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="fsms: flexible-structure-mounted manipulator systems. SI units, "
                       "radians; frequencies printed in Hz. Every command takes --json; "
                       f"the default rig (--params) is {DEFAULT_RIG} everywhere.")

# in the order `fsms --help` lists them
for _name, _cmd in (("model", model.model_cmd), ("modes", model.modes_cmd),
                    ("params", model.params_cmd), ("compile", model.compile_cmd),
                    ("demo", report.demo_cmd),
                    ("tf", model.tf_cmd), ("frf", identify.frf_cmd),
                    ("identify", identify.identify_cmd), ("damping", identify.damping_cmd),
                    ("greybox", identify.greybox_cmd), ("simulate", simulate.simulate_cmd),
                    ("move", move.move_cmd), ("move-map", move_map.move_map_cmd),
                    ("paper", report.paper_cmd), ("control", control.control_cmd),
                    ("tune", control.tune_cmd)):
    # the whole first docstring line (click would cut it at the first "eq.")
    app.command(_name, short_help=_cmd.__doc__.strip().splitlines()[0])(_cmd)
app.add_typer(rt.rt_app, name="rt", short_help="Real-time digital control (the paper's DACS): "
              "run the loop on a DAQ back end, replay a log.")

_state = {"debug": False}


def _debug_env() -> bool:
    return os.environ.get("FSMS_DEBUG", "").strip().lower() not in ("", "0", "false", "no")


@app.callback(invoke_without_command=True)
def _root(version: Annotated[bool, typer.Option("--version", help="Print the version.")]
          = False,
          debug: Annotated[bool, typer.Option(
              "--debug", help="Show the traceback of an internal error (also FSMS_DEBUG=1)."
          )] = False) -> None:
    if debug:
        _state["debug"] = True
    if version:
        typer.echo(f"fsms {__version__}")
        raise typer.Exit()


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A library warning as one line on stderr (no file name and source line)."""
    typer.echo(f"warning: {_one_line(message)}", err=True)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI and return its exit code.

    0 success; 2 bad input (one line on stderr: a usage error, an
    :class:`~fsms.errors.FsmsError`, a file the OS refused); 1 an internal error (a bug in
    fsms: one line, the traceback with ``--debug``); 130 interrupted. A command may exit 1
    itself (a failed run that saved its partial result).
    """
    command = typer.main.get_command(app)
    args = sys.argv[1:] if argv is None else list(argv)
    _state["debug"] = _debug_env()
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        rv = command.main(args=args, prog_name="fsms", standalone_mode=False)
        return rv if isinstance(rv, int) else 0
    except _cx.NoArgsIsHelpError:
        return 0  # the help text has been printed already
    except _cx.UsageError as exc:
        typer.echo(f"error: {_one_line(exc.format_message())}", err=True)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("error: interrupted", err=True)
        return 130
    except BrokenPipeError:
        return 0
    except FsmsError as exc:
        if _state["debug"]:
            traceback.print_exc()
        typer.echo(f"error: {_one_line(exc)}", err=True)
        return 2
    except OSError as exc:  # a path the user gave that cannot be read or written
        if _state["debug"]:
            traceback.print_exc()
        where = f"{exc.filename}: " if exc.filename else ""
        typer.echo(f"error: {where}{_one_line(exc.strerror or exc)}", err=True)
        return 2
    except Exception as exc:  # a bug in fsms, not the user's input
        if _state["debug"]:
            traceback.print_exc()
            typer.echo(f"internal error: {type(exc).__name__}: {_one_line(exc)}", err=True)
        else:
            typer.echo(f"internal error: {type(exc).__name__}: {_one_line(exc)} (run with "
                       "--debug for the traceback)", err=True)
        return 1
    finally:
        warnings.showwarning = shown
