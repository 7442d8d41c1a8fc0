"""The kinds of failure a user can cause, and the exit codes the CLI gives them."""

from __future__ import annotations

EXIT_OK = 0
EXIT_DAMAGED = 1  # the input recording is damaged or unreadable; what could be recovered is reported
EXIT_USAGE = 2  # a user mistake: bad path, bad chain, bad parameter, bad option
EXIT_UNREADABLE = 3  # INPUT is not a recording scanbatch can read (unknown format, empty, unsupported version)
EXIT_INTERRUPTED = 130  # SIGINT/SIGTERM: the temporary output was removed


class Interrupted(BaseException):
    """SIGTERM, raised in the main thread so a run cleans up as it does on Ctrl-C."""


class ScanbatchError(Exception):
    """A user mistake (bad path, chain, parameter or option): one clear line, exit code 2."""

    exit_code = EXIT_USAGE


class UnreadableInputError(ScanbatchError):
    """INPUT is not a recording scanbatch can read at all (random bytes, empty, an unsupported version): exit 3.

    Kept apart from a bad chain or option (2) so that a CI script can tell bad data from bad configuration."""

    exit_code = EXIT_UNREADABLE


class DamagedInputError(ScanbatchError):
    """The input recording cannot be read (or only partly): exit code 1."""

    exit_code = EXIT_DAMAGED


class RefusedDamageError(ScanbatchError):
    """--strict and the input is damaged: nothing is written, exit code 1.

    Not a DamagedInputError, so that the readers' code that reads around damage lets it through unchanged."""

    exit_code = EXIT_DAMAGED


class OutputError(ScanbatchError):
    """Writing the output failed (disk full, file too large, output folder gone): exit code 1."""

    exit_code = EXIT_DAMAGED
