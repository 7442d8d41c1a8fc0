"""Running a fleet's tasks on workers: a local pool of processes (``--jobs N``), reused from one recording to the
next, or a Dask distributed cluster (``--scheduler ADDRESS``) through ``Client.get_executor()``: both are
concurrent.futures executors, and one loop drives either.

A local worker that dies (SIGKILL, the kernel's OOM killer) takes the pool down with it, and every recording
then under way: those are tried again one at a time in a new pool, so that the one that killed its worker is
known; one that kills its worker again is given up, with its name. Dask retries a task whose worker died by
itself (``distributed.scheduler.allowed-failures``) and then gives it up as KilledWorker. Nothing done before is
lost either way: each output is complete once it is in place, and recorded as it comes back.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import multiprocessing
import os
import signal
import socket
import time
from collections import Counter, deque
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import forkserver
from urllib.parse import urlsplit

from scanbatch.errors import EXIT_DAMAGED, Interrupted, ScanbatchError
from scanbatch.fleet import adapter, work
from scanbatch.fleet.work import Outcome, Task
from scanbatch.version import __version__

CONNECT_SECONDS = 10.0  # how long to try reaching a Dask scheduler


class Pool:
    """Where tasks run. ``window``: how many are given out at once."""

    window = 1
    workers = 1
    where = ""

    def submit(self, task: Task) -> cf.Future[Outcome]:
        raise NotImplementedError

    def died(self, err: BaseException) -> str | None:
        """Why ``err`` means the worker running the task died (None: it does not)."""
        return None

    def restart(self) -> None:
        """Start anew after a worker died (a local pool is broken then)."""

    def stop(self) -> None:
        """An interrupt: stop what runs (its temporaries are removed) and what waits."""

    def close(self) -> None:
        pass


class LocalPool(Pool):
    """``jobs`` worker processes, forked from a server that has scanbatch imported (so a worker starts at once),
    each filtering one recording at a time (the memory bound of one run per worker)."""

    def __init__(self, jobs: int) -> None:
        self.workers = jobs
        self.window = 2 * jobs  # one waiting per worker, so that none waits for this process between recordings
        self.where = f"{jobs} local worker process{'es' if jobs > 1 else ''}"
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        self._context = multiprocessing.get_context(method)
        if method == "forkserver":
            self._context.set_forkserver_preload(list(adapter.PRELOAD))
            # the server starts now and imports the job while this process goes on reading the chains and INPUTs
            # (multiprocessing.forkserver.ensure_running: what the first worker's start would call, only earlier)
            forkserver.ensure_running()
        self._executor = self._start()

    def _start(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._context, initializer=work.init_worker)

    def submit(self, task: Task) -> cf.Future[Outcome]:
        return self._executor.submit(work.run_task, task)

    def died(self, err: BaseException) -> str | None:
        if isinstance(err, BrokenProcessPool):
            return "its worker process died (killed, or out of memory)"
        if isinstance(err, (Interrupted, KeyboardInterrupt)):
            return "its worker process was interrupted"
        return None

    def restart(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)
        self._executor = self._start()

    def stop(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)
        children = multiprocessing.active_children()
        for child in children:
            with contextlib.suppress(OSError):
                os.kill(child.pid or 0, signal.SIGTERM)  # the worker removes its temporaries and ends
        deadline = time.monotonic() + 30
        for child in children:
            child.join(max(0.0, deadline - time.monotonic()))

    def close(self) -> None:
        self._executor.shutdown(wait=True)


class DaskPool(Pool):
    """The workers of a Dask distributed cluster. Each needs scanbatch (the same version) and access to the
    recordings and OUTDIR; run them with ``--nthreads 1`` for one recording at a time per worker process."""

    def __init__(self, address: str) -> None:
        _check_reachable(address)
        try:
            from distributed import Client
        except ImportError:
            raise ScanbatchError(
                "--scheduler needs Dask distributed: install scanbatch's dask extra: pip install 'scanbatch[dask]'"
            ) from None
        try:
            self._client = Client(address, timeout=CONNECT_SECONDS, set_as_default=False)
        except (OSError, TimeoutError) as err:
            raise ScanbatchError(f"--scheduler {address}: cannot connect ({err})") from None
        try:
            versions = self._client.run(_worker_version)
        except Exception as err:
            self._client.close()
            raise ScanbatchError(
                f"--scheduler {address}: its workers cannot run scanbatch ({type(err).__name__}: {err}); "
                "install scanbatch there"
            ) from None
        if others := sorted({f"{v} on {w}" for w, v in versions.items() if v != __version__}):
            self._client.close()
            raise ScanbatchError(
                f"--scheduler {address}: its workers run another scanbatch ({', '.join(others[:3])}); this is "
                f"{__version__}: install the same version there"
            )
        threads = sum(self._client.nthreads().values()) or 1
        self.workers = len(versions)
        # one task per worker thread: a task waiting on a worker counts as failed with it when that worker dies,
        # and two such deaths give an innocent recording up (allowed-failures)
        self.window = threads
        self.where = f"{self.workers} Dask worker{'s' if self.workers != 1 else ''} at {address}"
        self._executor = self._client.get_executor(pure=False)

    def submit(self, task: Task) -> cf.Future[Outcome]:
        # Dask may run a task again after it ended (its result lost with a worker that died): its own output, put in
        # place by the first run, is then replaced (no other run writes into OUTDIR meanwhile: it is locked)
        return self._executor.submit(work.run_task, dataclasses.replace(task, replace=True))

    def died(self, err: BaseException) -> str | None:
        from distributed import KilledWorker

        if isinstance(err, KilledWorker):
            return "the Dask workers running it died each time it was tried (killed, or out of memory)"
        return None

    def stop(self) -> None:
        self._executor.shutdown(wait=False)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._executor.shutdown(wait=False)
        self._client.close()


def _worker_version() -> str:
    """Run on each Dask worker: the scanbatch it has (importing it there is the check that it has one)."""
    return __version__


def _check_reachable(address: str) -> None:
    """A scheduler that is not there is one line at once, not a wait for the client's timeout."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        return  # another transport (inproc, ucx): the client says
    try:
        with socket.create_connection((parts.hostname, parts.port or 8786), timeout=CONNECT_SECONDS):
            pass
    except OSError as err:
        raise ScanbatchError(f"--scheduler {address}: unreachable ({err.strerror or err})") from None


def open_pool(jobs: int | None, scheduler: str | None) -> Pool:
    if scheduler:
        return DaskPool(scheduler)
    return LocalPool(jobs or os.cpu_count() or 1)


def run(
    tasks: list[Task],
    pool: Pool,
    on_outcome: Callable[[Task, Outcome], None],
    on_note: Callable[[str], None],
    on_start: Callable[[Task], None] = lambda task: None,
) -> None:
    """Run every task on ``pool``, calling ``on_start`` as each is given out and ``on_outcome`` as it ends (in the
    calling thread); on an interrupt, stop the pool, take the outcomes already in, and let the interrupt go on."""
    waiting = deque(tasks)
    alone: deque[Task] = deque()  # under way when a worker died: tried again one at a time
    deaths: Counter[str] = Counter()
    running: dict[cf.Future[Outcome], Task] = {}
    broken = False
    try:
        while waiting or alone or running:
            if broken and not running:
                pool.restart()
                broken = False
            if not broken:
                if alone and not running:
                    task = alone.popleft()
                    running[pool.submit(task)] = task
                while not alone and waiting and len(running) < pool.window:
                    task = waiting.popleft()
                    on_start(task)
                    running[pool.submit(task)] = task
            done, _ = cf.wait(running, timeout=0.5, return_when=cf.FIRST_COMPLETED)
            for future in done:
                task = running.pop(future)
                try:
                    outcome = future.result()
                except BaseException as err:  # the task itself never raises: its worker or the pool failed
                    why = pool.died(err)
                    if why is None:
                        on_outcome(task, _failed(task, f"{type(err).__name__}: {err}"))
                        continue
                    broken = broken or isinstance(pool, LocalPool)
                    deaths[task.output] += 1
                    if deaths[task.output] > 1 or isinstance(pool, DaskPool):
                        on_outcome(task, _failed(task, f"{why}; nothing of it was written"))
                    else:  # its output may be in place by now (the pool fell while it was reported): replace it
                        alone.append(dataclasses.replace(task, replace=True))
                        on_note(f"{task.input}: {why} while it was filtered; it is tried again on its own")
                    continue
                on_outcome(task, outcome)
    except (KeyboardInterrupt, Interrupted):
        pool.stop()
        for future, task in running.items():
            if future.done() and not future.cancelled() and future.exception() is None:
                on_outcome(task, future.result())
        raise


def _failed(task: Task, error: str) -> Outcome:
    return Outcome(task.input, task.output, EXIT_DAMAGED, error)
