"""The kinds of failure a user can cause, and the exit codes the CLI gives them."""

from __future__ import annotations

import signal

EXIT_OK = 0
EXIT_DAMAGED = 1  # the input recording is damaged or unreadable; what could be recovered is reported
EXIT_USAGE = 2  # a user mistake: bad path, bad chain, bad parameter, bad option
EXIT_UNREADABLE = 3  # INPUT is not a recording scanbatch can read (unknown format, empty, unsupported version)
EXIT_TOO_CHANGED = 4  # --max-changed: the chain changed more of a topic's beams than allowed (the output is written)
EXIT_INTERRUPTED = 130  # SIGINT (128 + 2): the temporary output was removed
EXIT_TERMINATED = 143  # SIGTERM (128 + 15), likewise
EXIT_PIPE_CLOSED = 141  # the reader of stdout went away (128 + SIGPIPE), as the shell sees `cat` stop in `| head`


class Interrupted(BaseException):
    """SIGINT or SIGTERM, raised in the main thread so a run cleans up as it does on Ctrl-C.

    ``exit_code`` is 128 + the signal's number, the shells' convention; ``detail`` says what became of
    the output when it is not simply "nothing is left half-written" (a stream already sent down a pipe);
    ``kept`` names the outputs that were whole and in place before the signal came, and stay.
    """

    def __init__(self, signum: int = signal.SIGINT, detail: str = "", kept: tuple[str, ...] = ()) -> None:
        super().__init__(signum, detail)
        self.signum = signum
        self.detail = detail
        self.kept = kept

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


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
