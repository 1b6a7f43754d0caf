"""The convention shared by every command: options, errors, output, progress.

* positional inputs; ``--out FILE`` for the JSON document (stdout when absent),
  ``--plot FILE`` for the PNG, ``--quiet`` (no progress or messages on stderr), ``--seed``;
* every bad input ends the command with one ``Error: ...`` line on stderr and exit code 2
  (a solver failure or an unexpected error: exit code 1), never a traceback (set
  ``FITMATCH_DEBUG=1`` to see the traceback of an unexpected error);
* the JSON document: ``{"fitmatch": VERSION, "command": ..., "input": {...},
  "parameters": {...}, <command summary keys>, "result": <result.to_dict()>}``
  (see ``docs/guide/cli.md``).
"""

from __future__ import annotations

import os
import sys
import time

import click

from fitmatch.errors import DataNotFoundError, InputError, SolverError
from fitmatch.io import check_output_path, read_matches
from fitmatch.io import write_json as write_json_text
from fitmatch.results import to_jsonable

__all__ = ["CLIError", "fail", "standard_options", "Reporter", "emit", "document", "read_matches",
           "write_json", "check_outputs", "FitmatchGroup", "parse_k", "parse_perturb", "require_homography_matches",
           "to_jsonable"]


class CLIError(click.ClickException):
    """One ``Error: ...`` line on stderr, exit code 2 (bad input) or 1 (solver failure)."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code

    def show(self, file=None):
        click.echo(f"Error: {self.format_message()}", err=True)


def fail(message: str, exit_code: int = 2):
    """Stop the command with ``Error: message`` (exit code 2 by default)."""
    raise CLIError(message, exit_code)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


# click >= 8.2 reports a group called without a subcommand as this UsageError (it shows the help)
_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())


class FitmatchGroup(click.Group):
    """A group whose commands report every bad input as one ``Error:`` line (exit 2)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (click.ClickException, click.exceptions.Exit, click.Abort, KeyboardInterrupt, SystemExit):
            raise
        except (InputError, DataNotFoundError) as exc:
            raise CLIError(_one_line(exc)) from None
        except SolverError as exc:
            raise CLIError(f"solver failed: {_one_line(exc)}", exit_code=1) from None
        except (OSError, UnicodeDecodeError) as exc:
            name = getattr(exc, "filename", None)
            what = getattr(exc, "strerror", None) or str(exc)
            raise CLIError(f"{name!r}: {what}" if name else _one_line(what)) from None
        except Exception as exc:  # a bug, not a bad input: still one line, the traceback on request
            if os.environ.get("FITMATCH_DEBUG"):
                raise
            raise CLIError(f"unexpected {type(exc).__name__}: {_one_line(exc)} (FITMATCH_DEBUG=1 shows the "
                           f"traceback; please report it)", exit_code=1) from None

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _NO_ARGS_IS_HELP as exc:  # `fitmatch` or `fitmatch kslack` alone: the help text
            exc.show()
            rv = exc.exit_code
        except click.UsageError as exc:
            # click's own parsing errors (bad numbers, missing arguments): one line too
            hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
            click.echo(f"Error: {_one_line(exc.format_message())}{hint}", err=True)
            rv = 2
        except click.ClickException as exc:
            exc.show()
            rv = exc.exit_code
        except click.Abort:
            click.echo("Aborted!", err=True)
            rv = 1
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)


FitmatchGroup.group_class = FitmatchGroup


def out_option(f):
    return click.option("--out", "out", default=None, metavar="FILE",
                        help="Write the JSON result to FILE (default: stdout).")(f)


def plot_option(f):
    return click.option("--plot", "plot", default=None, metavar="FILE", help="Write a PNG figure to FILE.")(f)


def quiet_option(f):
    return click.option("--quiet", "-q", "quiet", is_flag=True,
                        help="No progress or messages on stderr (errors still show).")(f)


def seed_option(help_text: str = "Seed of the random choices (runs are reproducible from it).", default: int = 0):
    return click.option("--seed", "seed", type=click.IntRange(min=0), default=default, show_default=True,
                        help=help_text)


def standard_options(*, plot: bool = True, seed_help: str | None = None):
    """``--out``, ``--plot`` (when ``plot``), ``--quiet``, ``--seed`` in that order."""

    def deco(f):
        f = seed_option(seed_help or "Seed of the random choices (runs are reproducible from it).")(f)
        f = quiet_option(f)
        if plot:
            f = plot_option(f)
        return out_option(f)

    return deco


def check_outputs(out=None, plot=None):
    """Fail before any work when ``--out`` / ``--plot`` cannot be written."""
    if out not in (None, "-"):
        check_output_path(out, "--out")
    if plot is not None:
        check_output_path(plot, "--plot")


def write_json(data, out: str | None, quiet: bool = False) -> None:
    """Write ``data`` as JSON to the file ``out``, or to stdout when ``out`` is None or '-'."""
    if out in (None, "-"):
        sys.stdout.write(write_json_text(data))
        sys.stdout.flush()
    else:
        write_json_text(data, out)
        if not quiet:
            click.echo(f"wrote {out}", err=True)


def document(command: str, inputs: dict, parameters: dict, result=None, **summary) -> dict:
    """The JSON document of a command (see the module docstring)."""
    import fitmatch

    doc = {"fitmatch": fitmatch.__version__, "command": command, "input": inputs, "parameters": parameters}
    doc.update(summary)
    if result is not None:
        doc["result"] = result.to_dict() if hasattr(result, "to_dict") else result
    return doc


def emit(doc: dict, out, quiet: bool) -> None:
    """Write the document (stdout or ``--out``)."""
    write_json(doc, out, quiet)


class Reporter:
    """Messages and progress bars on stderr (rich), all silent with ``--quiet``."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self._console = None
        self.t0 = time.perf_counter()

    @property
    def console(self):
        if self._console is None:
            from rich.console import Console

            self._console = Console(stderr=True, highlight=False)
            if not self._console.is_terminal:  # a log file: lines as long as the messages need
                self._console = Console(stderr=True, highlight=False, width=160)
        return self._console

    def say(self, msg: str) -> None:
        if not self.quiet:
            self.console.print(msg, markup=False, soft_wrap=True)

    def progress(self, label: str):
        """A rich progress context: ``with rep.progress("K-slack") as bar: bar(done, total, text)``."""
        return _Bar(self, label)


class _Bar:
    def __init__(self, rep: Reporter, label: str):
        self.rep = rep
        self.label = label
        self._prog = None
        self._task = None

    def __enter__(self):
        if not self.rep.quiet:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
            from rich.table import Column

            self._prog = Progress(TextColumn("[bold]{task.fields[label]}", table_column=Column(no_wrap=True,
                                                                                                min_width=15)),
                                  BarColumn(bar_width=20), TextColumn("{task.description}",
                                                                      table_column=Column(ratio=1, no_wrap=True)),
                                  TimeElapsedColumn(), console=self.rep.console, transient=False, expand=True)
            self._prog.__enter__()
            self._task = self._prog.add_task("", total=None, label=self.label)
        return self

    def __call__(self, done=None, total=None, text: str = "") -> None:
        if self._prog is not None:
            self._prog.update(self._task, completed=done, total=total, description=text)

    def stage(self, label: str, done=None, total=None, text: str = "") -> None:
        """Report on a named stage; a new stage gets its own line."""
        if self._prog is None:
            return
        if label != self.label:
            self._prog.update(self._task, completed=1, total=1)
            self.label = label
            self._task = self._prog.add_task("", total=None, label=label)
        self(done, total, text)

    def __exit__(self, *exc):
        if self._prog is not None:
            t = self._prog.tasks[-1] if self._prog.tasks else None
            if t is not None and t.total is None:
                self._prog.update(self._task, completed=1, total=1)
            self._prog.__exit__(*exc)
        return False


def parse_k(text: str):
    """``--k``: ``"10%"`` -> 0.1, ``"0.1"`` -> 0.1, ``"25"`` -> 25, ``"all"`` -> "all".

    Examples
    --------
    >>> parse_k("10%"), parse_k("25"), parse_k("0.2"), parse_k("all")
    (0.1, 25, 0.2, 'all')
    """
    t = str(text).strip().lower()
    if t in ("all", "n"):
        return "all"
    try:
        if t.endswith("%"):
            v = float(t[:-1]) / 100.0
        elif t.isdigit():
            return int(t) if int(t) >= 1 else fail(f"--k {text!r}: must be >= 1")
        else:
            v = float(t)
    except ValueError:
        fail(f"--k {text!r}: expected an int, a fraction, a percentage or 'all'")
    if not 0 < v <= 1:
        fail(f"--k {text!r}: a fraction must be in (0, 1] (a percentage in (0%, 100%])")
    return v


def parse_perturb(text):
    """``--perturb FRACTION:PIXELS`` -> (fraction, pixels), or None."""
    if text is None:
        return None
    try:
        frac, px = (float(v) for v in text.split(":"))
    except ValueError:
        fail(f"--perturb {text!r}: expected FRACTION:PIXELS, e.g. 0.15:5")
    if not (0 <= frac <= 1 and px >= 0):
        fail(f"--perturb {text!r}: FRACTION must be in [0, 1] and PIXELS >= 0")
    return frac, px


def require_homography_matches(m, name: str = "MATCHES") -> None:
    """One wording, for every command, of the match sets no homography can be fitted to:
    fewer than 4 matches, or all points of one image collinear or coincident."""
    import numpy as np

    what = f"{name} {m.source!r}"
    if len(m) < 4:
        fail(f"{what}: a homography needs at least 4 matches, the file has {len(m)}")
    for side, pts in (("image 1", m.src), ("image 2", m.dst)):
        c = pts - pts.mean(axis=0)
        s = np.linalg.svd(c, compute_uv=False)
        if s[-1] <= 1e-9 * max(s[0], 1.0):
            fail(f"{what}: the points of {side} are all collinear or coincident, no homography is determined")
