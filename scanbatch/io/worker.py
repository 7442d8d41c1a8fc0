"""One background thread that runs write jobs in order, so compression and I/O overlap the filtering."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from scanbatch.errors import OutputError, ScanbatchError


class WriteWorker(threading.Thread):
    """Runs submitted jobs in order; the first failure is kept and re-raised in the submitting thread."""

    def __init__(self, name: str, depth: int = 8) -> None:
        super().__init__(daemon=True, name=name)
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue(maxsize=depth)
        self.error: BaseException | None = None
        self.start()

    def run(self) -> None:
        while (job := self._jobs.get()) is not None:
            if self.error is None:
                try:
                    job()
                except BaseException as err:  # handed to the caller by check()
                    self.error = err

    def submit(self, job: Callable[[], None]) -> None:
        self.check()
        self._jobs.put(job)

    def check(self) -> None:
        """Raise the worker's failure here: scanbatch's own errors (and a closed pipe, which stops a run quietly)
        as they are, others as an OutputError."""
        error = self.error
        if error is None:
            return
        if isinstance(error, ScanbatchError | KeyboardInterrupt | BrokenPipeError):
            raise error
        reason = error.strerror if isinstance(error, OSError) and error.strerror else str(error) or type(error).__name__
        raise OutputError(f"writing the output failed: {reason}") from error

    def finish(self) -> None:
        """Run what is queued, stop, and raise the first failure if any."""
        self._jobs.put(None)
        self.join()
        self.check()

    def cancel(self) -> None:
        """Drop what is queued and stop."""
        self.error = self.error or RuntimeError("cancelled")
        self._jobs.put(None)
        self.join()
