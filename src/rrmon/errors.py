"""Errors a user can cause, each with the exit code the command line returns.

Exit codes (documented in the README):
  0  the analysis ran, whatever its status
  2  usage or configuration error
  3  unreadable or unusable input (for ``evaluate``: no session could be analysed)
  4  internal error (a bug: please report it)
  5  the results could not be written (disk full, folder gone); the result was printed
  130  interrupted (Ctrl-C); one line says what was kept
  143  ended by SIGTERM, 129 by SIGHUP: handled exactly as Ctrl-C (``rrmon.workers``)

``monitor`` ends its session on Ctrl-C, SIGTERM or SIGHUP as at the end of its input:
the summary and the report are written and the exit code is that of the session (0).
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_INPUT = 3
EXIT_INTERNAL = 4
EXIT_OUTPUT = 5
EXIT_INTERRUPTED = 130


class RrmonError(Exception):
    """Base class: a problem a person can fix, with a message written for them."""

    exit_code = EXIT_INTERNAL


class ConfigError(RrmonError):
    """A configuration file or option is wrong (unknown key, wrong type, out of range)."""

    exit_code = EXIT_USAGE


class UsageError(RrmonError):
    """Command-line arguments that do not fit together."""

    exit_code = EXIT_USAGE


class InputError(RrmonError):
    """An input file, stream or topic cannot be read or holds no usable video."""

    exit_code = EXIT_INPUT


class PoseModelError(RrmonError):
    """The pose model cannot be found or loaded."""

    exit_code = EXIT_USAGE


class OutputError(RrmonError):
    """The run's results could not be written; the computed result was printed first."""

    exit_code = EXIT_OUTPUT


class Interrupted(RrmonError):
    """Ctrl-C: the message says what the interrupted run kept ("interrupted; …")."""

    exit_code = EXIT_INTERRUPTED
