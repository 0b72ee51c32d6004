"""
Exit codes and error lines shared by the mosts_analysis commands.

A command never shows the user a traceback: an expected error (a bad bag, a bad option)
is one line ``prog: reason`` and exit code 2, Ctrl-C is 130, anything else one line
``prog: internal error: ...`` and 3. Output that cannot be written is code 2; a closed pipe
(``energy_report BAG | head``) ends the output quietly.
"""
from __future__ import annotations

import os
import sys

__all__ = ['USER_ERROR', 'INTERNAL_ERROR', 'INTERRUPTED', 'guarded', 'write_output',
           'write_json']

USER_ERROR = 2
INTERNAL_ERROR = 3
INTERRUPTED = 130


def guarded(prog: str, expected: tuple, work):
    """Return (0, ``work()``), or (exit code, None) with the error's line on stderr."""
    try:
        return 0, work()
    except expected as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return USER_ERROR, None
    except KeyboardInterrupt:
        return INTERRUPTED, None
    except Exception as exc:  # noqa: BLE001 - never a traceback for the user
        print(f'{prog}: internal error: {type(exc).__name__}: {exc}', file=sys.stderr)
        return INTERNAL_ERROR, None


def write_output(prog: str, write) -> int:
    """Run ``write()``, which prints the command's output; return the exit code."""
    try:
        write()
        sys.stdout.flush()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError as exc:
        print(f'{prog}: cannot write output: {exc}', file=sys.stderr)
        return USER_ERROR
    return 0


def write_json(text: str, dest: str) -> None:
    """Write JSON ``text`` to the file ``dest``, or to stdout when ``dest`` is '-'."""
    if dest == '-':
        print(text)
    else:
        with open(dest, 'w') as fh:
            fh.write(text + '\n')
