"""How every program of the project ends when something goes wrong: one line
``<prog>: error: <message>`` on stderr and exit status 2, never a traceback for a
:class:`~models.errors.TwinrigError`.

The rule for ``<prog>``: the command a user types to start the program, as its ``--help``
usage line shows it (it is the argparse parser's ``prog``, so argparse's own usage errors begin
with the same word):

- ``twinrig`` for the console script (also when started as ``python -m twinrig``: the same
  program);
- ``python -m <package.module>`` for a module's own entry point (``python -m hw.emulator``,
  ``python -m hw.canopen_emulator``, ``python -m hw.relay``, ``python -m planners.plan``,
  ``python -m twinrig.commands_hw``);
- a script run by its path (``bench/*.py``, ``scenes/*/generate.py``): its file name, as
  argparse's default ``prog`` shows it (``bench_hw.py``), :func:`run_script`.

Every ``if __name__ == "__main__":`` of the project goes through :func:`run_program` or
:func:`run_script` (``tests/test_entry_points.py`` finds them all and checks that).

Exit statuses (:func:`run_program`): 0 done (or what the program returned); 2 bad input, an
infeasible request, or a file or socket the OS refused (naming it); 3 an internal error (a bug:
``TWINRIG_DEBUG=1`` prints its traceback); 130 interrupted (Ctrl-C). An argparse usage error
prints the usage above its ``<prog>: error: ...`` line and exits 2, as argparse does.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable
from typing import TextIO

from models.errors import TwinrigError

#: Exit status of bad input, an infeasible request or a refused file/socket.
EXIT_ERROR = 2
#: Exit status of an internal error (a bug).
EXIT_INTERNAL = 3
#: Exit status after Ctrl-C (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130


def one_line(message: object) -> str:
    """``message`` as one line: its lines joined by ``" / "`` (blank ones dropped)."""
    parts = [s.strip() for s in str(message).splitlines() if s.strip()]
    return " / ".join(parts)


def error_line(prog: str, message: object) -> str:
    """``<prog>: error: <message on one line>``."""
    return f"{prog}: error: {one_line(message)}"


def _no_open_line() -> str:
    return ""


def run_program(prog: str, body: Callable[[], int | None], *,
                fresh_line: Callable[[], str] = _no_open_line,
                stream: TextIO | None = None) -> int:
    """Run a program's ``body`` and turn what it raises into the project's exit rule.

    Args:
        prog: the program as the user typed it (see the module docstring).
        body: the program; its return value (None: 0) is the exit status.
        fresh_line: what to print before an error line (the CLI's: a newline when a progress
            bar is still drawn, so the error starts a line).
        stream: where errors go (default: the current ``sys.stderr``).

    Returns:
        The exit status. ``SystemExit`` (argparse's ``--help`` and usage errors) passes through.
    """
    err = stream if stream is not None else sys.stderr
    try:
        return int(body() or 0)
    except TwinrigError as e:
        print(f"{fresh_line()}{error_line(prog, e)}", file=err)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted", file=err)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # an OSError: before that branch (`twinrig ... | head`)
        return 0
    except OSError as e:  # a file or socket the user named: say which and why
        where = f" {e.filename!r}" if getattr(e, "filename", None) else ""
        print(f"{fresh_line()}{prog}: error:{where} {one_line(e.strerror or e)}", file=err)
        return EXIT_ERROR
    except MemoryError:
        print(f"{fresh_line()}{prog}: error: out of memory — the request is too large for "
              f"this machine", file=err)
        return EXIT_ERROR
    except Exception as e:  # a bug: say so plainly, keep the traceback for TWINRIG_DEBUG
        if os.environ.get("TWINRIG_DEBUG"):
            traceback.print_exc()
        print(f"{fresh_line()}{prog}: internal error: {type(e).__name__}: {one_line(e)} "
              "(set TWINRIG_DEBUG=1 for the traceback, and please report it)", file=err)
        return EXIT_INTERNAL


def run_script(path: str, body: Callable[[], int | None]) -> int:
    """:func:`run_program` for a script run by its path (``bench/``, ``scenes/*/generate.py``):
    ``<prog>`` is its file name, as argparse's default ``prog`` shows it
    (``bench_hw.py: error: ...``)."""
    return run_program(os.path.basename(path), body)
