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
import time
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
    """A small progress bar on stderr: redrawn in place on a terminal, a line per ~10 % otherwise."""

    def __init__(self, total: int, label: str, unit: str = "runs", stream=None, enabled: bool = True):
        self.total, self.label, self.unit = max(int(total), 1), label, unit
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.done = 0
        self.t0 = time.perf_counter()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._next_pct = 10

    def update(self, n: int) -> None:
        self.done += int(n)
        if not self.enabled:
            return
        pct = 100.0 * self.done / self.total
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        width = 28
        fill = int(width * self.done / self.total)
        line = (f"{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} {self.unit} "
                f"{pct:5.1f}%  {rate:,.0f} {self.unit}/s  eta {eta:,.0f} s")
        if self._tty:
            self.stream.write("\r" + line)
            if self.done >= self.total:
                self.stream.write("\n")
            self.stream.flush()
        elif pct >= self._next_pct or self.done >= self.total:
            self.stream.write(line + "\n")
            self.stream.flush()
            while self._next_pct <= pct:
                self._next_pct += 10
