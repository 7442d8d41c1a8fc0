"""One background thread that runs write jobs in order, so compression and I/O overlap the filtering."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from scanbatch.errors import OutputError, ScanbatchError

# Bytes the jobs not yet finished may hold (copied chunks, chunks to compress); one larger job runs alone.
QUEUED_BYTES = 32 << 20


class WriteWorker(threading.Thread):
    """Runs submitted jobs in order; the first failure is kept and re-raised in the submitting thread.

    At most ``depth`` jobs wait, and the jobs not yet finished hold at most ``budget`` bytes between them
    (as their submitters state), so the queue's memory does not grow with the size of the chunks.
    """

    def __init__(self, name: str, depth: int = 8, budget: int = QUEUED_BYTES) -> None:
        super().__init__(daemon=True, name=name)
        self._jobs: queue.Queue[tuple[Callable[[], None], int] | None] = queue.Queue(maxsize=depth)
        self._budget = budget
        self._held = 0  # bytes of the jobs submitted and not yet finished
        self._room = threading.Condition()
        self.error: BaseException | None = None
        self.start()

    def run(self) -> None:
        while (item := self._jobs.get()) is not None:
            job, size = item
            if self.error is None:
                try:
                    job()
                except BaseException as err:  # handed to the caller by check()
                    self.error = err
            del job, item  # the job's data goes now, not when the next one arrives
            with self._room:
                self._held -= size
                self._room.notify()

    def submit(self, job: Callable[[], None], size: int = 0) -> None:
        """Queue ``job``, which holds ``size`` bytes until it has run; waits while the budget is spent."""
        self.check()
        with self._room:
            while self._held and self._held + size > self._budget and self.error is None:
                self._room.wait(0.1)
            self._held += size
        self._jobs.put((job, size))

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
