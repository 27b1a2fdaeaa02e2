"""One seam for running independent work items: in-process, local processes, or a Dask cluster.

    with make_executor("local") as ex:                  # or "serial", "local:4", "dask://10.0.0.5:8786"
        for i, result in ex.imap_unordered(run_chunk, items):
            ...

`fn` must be a module-level function and the items picklable (they travel to other processes or hosts).
Results come back as they complete, each with the index of its item, so the caller can show progress and
reassemble in order. Monte Carlo (`quadlink montecarlo`) and tuning (`quadlink tune`) use nothing else,
so moving a sweep from a laptop to a cluster is `--executor dask://HOST:PORT` and nothing more.

Dask is an optional extra (`pip install 'quadlink[cluster]'`, i.e. dask[distributed]); every machine
of the cluster needs quadlink installed, because the workers import quadlink.batch_* to run the items.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys
import threading
import time
import weakref
from typing import Callable, Iterable, Iterator

SPEC_HELP = "serial | local | local:N | dask://HOST:PORT"


class ExecutorError(ValueError):
    """Bad executor spec or an unreachable cluster; one line, names the value."""


class Executor:
    workers = 1
    kind = "serial"

    def imap_unordered(self, fn: Callable, items: Iterable) -> Iterator:
        for i, it in enumerate(items):
            yield i, fn(it)

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return self.kind

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class SerialExecutor(Executor):
    """Everything in this process (tests, debugging, `--executor serial`)."""


class LocalExecutor(Executor):
    """A pool of local worker processes (spawned, so it is safe whatever threads the parent runs)."""

    kind = "local"

    def __init__(self, workers: int | None = None):
        self.workers = workers or available_cpus()
        self._pool = None

    def _get(self):
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers,
                                                mp_context=multiprocessing.get_context("spawn"))
        return self._pool

    def imap_unordered(self, fn, items):
        items = list(items)
        if self.workers == 1 or len(items) == 1:
            yield from Executor.imap_unordered(self, fn, items)
            return
        pool = self._get()
        futs = {pool.submit(fn, it): i for i, it in enumerate(items)}
        try:
            for f in cf.as_completed(futs):
                yield futs[f], f.result()
        finally:
            for f in futs:
                f.cancel()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def describe(self):
        return f"local ({self.workers} process{'es' if self.workers != 1 else ''})"


class DaskExecutor(Executor):
    """Items as Dask futures on a distributed cluster (client.map + as_completed)."""

    kind = "dask"

    def __init__(self, address: str | None = None, client=None, timeout_s: float = 10.0):
        try:
            import distributed
        except ImportError:
            raise ExecutorError(f"--executor dask://{address or ''} needs Dask: pip install 'quadlink[cluster]' "
                                "(dask[distributed])") from None
        self._own = client is None
        if client is None:
            try:
                client = distributed.Client(f"tcp://{address}", timeout=timeout_s)
            except (OSError, TimeoutError) as e:
                raise ExecutorError(f"cannot reach the Dask scheduler at {address!r}: {e}") from None
        self.client = client
        self.address = address or getattr(client.scheduler, "address", "?")
        try:
            self.workers = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
        except Exception:                            # noqa: BLE001 -- informational only
            self.workers = 1

    def imap_unordered(self, fn, items):
        from distributed import as_completed
        items = list(items)
        futs = self.client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        try:
            for f in as_completed(futs):
                yield index[f.key], f.result()
        finally:
            for f in futs:
                f.cancel()

    def close(self):
        if self._own:
            self.client.close()

    def describe(self):
        return f"dask ({self.address}, {self.workers} worker thread{'s' if self.workers != 1 else ''})"


def available_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                          # not Linux
        return max(1, os.cpu_count() or 1)


def make_executor(spec: str | None = "local") -> Executor:
    """Parse an executor spec (SPEC_HELP); raises ExecutorError naming the bad value."""
    spec = (spec or "local").strip()
    if spec == "serial":
        return SerialExecutor()
    if spec == "local":
        return LocalExecutor()
    if spec.startswith("local:"):
        n = spec[len("local:"):]
        if not n.isdigit() or int(n) < 1:
            raise ExecutorError(f"--executor {spec!r}: worker count must be an integer >= 1 ({SPEC_HELP})")
        return LocalExecutor(int(n))
    if spec.startswith("dask://"):
        addr = spec[len("dask://"):].rstrip("/")
        host, sep, port = addr.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ExecutorError(f"--executor {spec!r}: expected dask://HOST:PORT, e.g. dask://10.0.0.5:8786")
        return DaskExecutor(addr)
    raise ExecutorError(f"--executor {spec!r}: expected {SPEC_HELP}")


class Progress:
    """A small progress bar on stderr: redrawn in place on a terminal, one line per update otherwise -- and at
    least once every `every_s` seconds while work is outstanding (a background ticker), so a long sweep whose
    chunks finish rarely still shows it is alive, with the elapsed time."""

    def __init__(self, total: int, label: str, unit: str = "runs", stream=None, enabled: bool = True,
                 every_s: float = 1.0):
        self.total, self.label, self.unit = max(int(total), 1), label, unit
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.done = 0
        self.t0 = time.perf_counter()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._lock = threading.Lock()
        self._last = self.t0
        self._stop = threading.Event()
        if enabled and every_s > 0:
            threading.Thread(target=_tick, args=(weakref.ref(self), self._stop, every_s), daemon=True,
                             name=f"progress-{label}").start()

    def line(self) -> str:
        pct = 100.0 * self.done / self.total
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = f"{(self.total - self.done) / rate:,.0f} s" if rate > 0 else "?"
        width = 28
        fill = int(width * self.done / self.total)
        return (f"{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} {self.unit} "
                f"{pct:5.1f}%  {rate:,.1f} {self.unit}/s  elapsed {el:,.0f} s  eta {eta}")

    def _show(self) -> None:
        with self._lock:
            finished = self.done >= self.total
            self.stream.write(("\r" if self._tty else "") + self.line() + ("\n" if finished or not self._tty else ""))
            self.stream.flush()
            self._last = time.perf_counter()
            if finished:
                self._stop.set()

    def update(self, n: int) -> None:
        self.done += int(n)
        if self.enabled and not self._stop.is_set():
            self._show()

    def close(self) -> None:
        """Stop the ticker (also stopped when done reaches total, or when the bar is garbage collected)."""
        self._stop.set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _tick(ref, stop: threading.Event, every_s: float) -> None:
    while not stop.wait(every_s / 4):
        bar = ref()
        if bar is None:
            return
        if time.perf_counter() - bar._last >= every_s:
            bar._show()
        del bar
