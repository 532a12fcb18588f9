"""How an fjfsim run ends when it does not end well: the exception types and their exit statuses.

Every task, scene and library check raises one of these; the ``fjfsim`` command prints the message
on one line and exits with the type's ``exit_status`` (docs/errors.md):

=====  ===========================================================================================
 0     done
 1     an unexpected error: a bug, printed with its traceback
 2     :class:`UserError`: bad input, refused before anything was simulated
 3     :class:`IncompleteResult`: the run ended but its result is incomplete (``complete: false``)
 4     :class:`OutputError`: the result was computed but a file could not be written (full disk)
 128+N :class:`Interrupted` by signal N: 129 SIGHUP, 130 SIGINT (Ctrl-C), 138 SIGUSR1,
       140 SIGUSR2, 143 SIGTERM (a cluster's cancel or time limit)
=====  ===========================================================================================

This module imports nothing from fjfsim, so that every other module may raise these.
"""

from __future__ import annotations

import signal

JOB_ERROR_FILE = "error.json"
"""What a failed ``fjfsim`` job leaves in its output folder: ``{"exit_status": n, "error": "..."}``."""


class UserError(ValueError):
    """Bad input a user can fix (a setting, a file): the message names the setting and what is allowed.

    A ValueError, so that code which catches the library's ValueError refusals still catches it."""

    exit_status = 2


class IncompleteResult(Exception):
    """A task ran but could not finish its result; what it has is written, marked ``complete: false``."""

    exit_status = 3


class OutputError(Exception):
    """An output file could not be written (a full disk, a folder gone); ``results`` holds what was computed."""

    exit_status = 4

    def __init__(self, message: str, results: dict | None = None):
        super().__init__(message)
        self.results = results

    def __str__(self) -> str:
        return str(self.args[0])


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGTERM, SIGHUP, SIGUSR1/2, or SIGINT), handled as Ctrl-C is.

    A KeyboardInterrupt, so that every ``except KeyboardInterrupt`` treats it alike and no
    ``except Exception`` swallows it."""

    def __init__(self, signum: int):
        super().__init__(int(signum))
        self.signum = int(signum)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum

    def __str__(self) -> str:
        return f"interrupted by {signal.Signals(self.signum).name}"


def exit_status_of(error: BaseException) -> int:
    """The exit status the ``fjfsim`` command gives for ``error`` (1 for anything unexpected)."""
    if isinstance(error, (UserError, IncompleteResult, OutputError, Interrupted)):
        return error.exit_status
    return 128 + signal.SIGINT if isinstance(error, KeyboardInterrupt) else 1


def message_of(error: BaseException) -> str:
    """``str(error)``, without the quotes ``str()`` puts around a KeyError's message."""
    if isinstance(error, KeyError) and len(error.args) == 1 and isinstance(error.args[0], str):
        return error.args[0]
    return str(error)
