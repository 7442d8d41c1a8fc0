"""The console script. Signals are handled before anything heavy is imported, so that Ctrl-C or SIGTERM at
any moment ends the run with one line and exit code 130 or 143 (a run under way removes its temporary output)."""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any

from scanbatch.errors import Interrupted


def main() -> None:
    def interrupted(signum: int, frame: Any) -> None:
        raise Interrupted(signum)

    def swallowed(unraisable: Any) -> None:
        """A signal that came while Python ran a finaliser or a weak reference's callback: there the exception
        is printed and dropped, so the signal is sent again (from a thread, a moment later: a handler run inside
        this hook would be dropped too), to be raised where the run can clean up."""
        if isinstance(unraisable.exc_value, Interrupted):
            threading.Timer(0.01, os.kill, (os.getpid(), unraisable.exc_value.signum)).start()
        else:
            sys.__unraisablehook__(unraisable)

    sys.unraisablehook = swallowed

    # SIGINT too: a KeyboardInterrupt would reach click while it parses the arguments, which then says
    # "Aborted!" (or a blank line) and exits 1; Interrupted passes through click to the one line below.
    signal.signal(signal.SIGINT, interrupted)
    signal.signal(signal.SIGTERM, interrupted)
    try:
        from scanbatch.cli import cli

        cli(prog_name="scanbatch")
    except (KeyboardInterrupt, Interrupted) as err:  # while starting up or parsing arguments
        stop = err if isinstance(err, Interrupted) else Interrupted()
        sys.stderr.write(f"scanbatch: error: interrupted ({stop.name}); nothing is left half-written\n")
        sys.exit(stop.exit_code)
    finally:  # the command is over and has said how it ended: a signal now would only cut the exit short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
