"""Where batched work runs: in this process, or on a ``dask.distributed`` cluster.

Grids (maps, ``limits``, batch simulation) are cut into chunks by the code
that owns them (:func:`compliant.analysis.maps.evaluate_grid`); an executor
only evaluates a list of independent chunks with one function and hands the
results back in the order of the list. The same function evaluates the same
chunks whichever executor runs them, so the results are identical, bit for
bit, in process and on a cluster (a chunk's random numbers are derived from
its index, never from where or when it runs).

Three places, named as the ``--scheduler`` option names them
(:func:`parse_scheduler`):

- ``local``: this process, chunk after chunk (:class:`InProcess`);
- ``local:N``: a ``dask.distributed.LocalCluster`` of ``N`` worker processes
  on this machine (127.0.0.1 only, no dashboard);
- an address such as ``tcp://host:8786``: a running scheduler (``dask
  scheduler``) and its workers (``dask worker``), which must import the same
  version of ``compliant``.

On a cluster the chunks are futures: results are collected as they complete
(``as_completed``, which feeds the progress callback), a chunk lost with its
worker is recomputed by Dask on another one, and an exception (Ctrl-C
included) cancels every future still pending before it propagates.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from compliant._threads import single_threaded_blas
from compliant.models.parameters import ParameterError

if TYPE_CHECKING:
    from distributed import Client

T = TypeVar("T")
R = TypeVar("R")

#: The in-process executor's name (the ``--scheduler`` default).
LOCAL = "local"
#: Seconds to wait for a scheduler to answer before giving up.
CONNECT_TIMEOUT = 10.0
#: What ``--scheduler`` accepts (error messages).
SCHEDULER_SYNTAX = (
    "local (this process), local:N (N >= 1 worker processes on this machine) or the "
    "address of a running dask scheduler, e.g. tcp://host:8786"
)

_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://\S+$|^[A-Za-z0-9_.\-\[\]:]+:\d+$")


class Executor(Protocol):
    """Evaluates ``fn`` on every item and returns the results in the items' order."""

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        progress: Callable[[int], None] | None = None,
    ) -> list[R]:
        """``[fn(item) for item in items]``; ``progress(i)`` after item ``i`` completes."""
        ...


def _chunk(fn: Callable[[T], R], item: T) -> R:
    """One chunk, with BLAS on one thread (as every hot path here runs, in any process)."""
    with single_threaded_blas():
        return fn(item)


class InProcess:
    """This process, one chunk after another (a KeyboardInterrupt stops between chunks)."""

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        progress: Callable[[int], None] | None = None,
    ) -> list[R]:
        out = []
        for i, item in enumerate(items):
            out.append(_chunk(fn, item))
            if progress is not None:
                progress(i)
        return out


class DaskExecutor:
    """Chunks as futures of a ``dask.distributed`` client (its cluster's workers).

    Parameters
    ----------
    client : distributed.Client
        Connected client; the executor does not close it.
    """

    def __init__(self, client: Client) -> None:
        self.client = client

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        progress: Callable[[int], None] | None = None,
    ) -> list[R]:
        from functools import partial

        from distributed import as_completed

        if not items:
            return []
        # pure=False: every chunk is its own task (no hashing of the inputs).
        futures = self.client.map(partial(_chunk, fn), list(items), pure=False)
        where = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(futures)
        try:
            # with_results: results arrive in batches as they complete (no round
            # trip per future); a chunk's own exception is re-raised here.
            for fut, res in as_completed(futures, with_results=True):
                i = where[fut.key]
                out[i] = res
                fut.release()
                if progress is not None:
                    progress(i)
        except BaseException:
            self.client.cancel(futures)
            raise
        return out


@dataclass(frozen=True)
class Scheduler:
    """A parsed ``--scheduler`` value.

    Attributes
    ----------
    text : str
        As given.
    workers : int or None
        ``local:N``: the number of worker processes; None otherwise.
    address : str or None
        The address of a running scheduler; None for ``local`` and ``local:N``.
    """

    text: str
    workers: int | None = None
    address: str | None = None

    @property
    def in_process(self) -> bool:
        return self.workers is None and self.address is None


def parse_scheduler(text: str, what: str = "--scheduler") -> Scheduler:
    """Parse ``local``, ``local:N`` or a scheduler address.

    Raises
    ------
    ParameterError
        One line naming the value and what is allowed.
    """
    t = text.strip()
    if t == LOCAL:
        return Scheduler(t)
    if t.startswith(LOCAL + ":"):
        n = t[len(LOCAL) + 1 :]
        if not n.isdigit() or int(n) < 1:
            raise ParameterError(f"{what} {text!r}: local:N needs a whole number N >= 1")
        return Scheduler(t, workers=int(n))
    if _ADDRESS.match(t):
        return Scheduler(t, address=t)
    raise ParameterError(f"{what} {text!r}: must be {SCHEDULER_SYNTAX}")


def _worker_env(workers: int) -> dict[str, str]:
    """Threads per worker process of a LocalCluster: the cores shared out, BLAS on one."""
    cores = max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    env = {v: "1" for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env["NUMBA_NUM_THREADS"] = str(max(1, cores // workers))
    return {k: os.environ.get(k, v) for k, v in env.items()}


@contextlib.contextmanager
def open_executor(
    scheduler: str | Scheduler, timeout: float = CONNECT_TIMEOUT, what: str = "--scheduler"
) -> Iterator[Executor]:
    """The executor that ``scheduler`` names, open for the block.

    ``local:N`` starts a LocalCluster (127.0.0.1, no dashboard, one thread per
    worker process) and stops it after the block; an address is connected to
    (and only the connection is closed after the block).

    Raises
    ------
    ParameterError
        A malformed value, or no scheduler answering at the address within
        ``timeout`` seconds.
    """
    spec = parse_scheduler(scheduler, what) if isinstance(scheduler, str) else scheduler
    if spec.in_process:
        yield InProcess()
        return
    import logging

    from distributed import Client, LocalCluster

    if spec.workers is not None:
        with (
            LocalCluster(
                n_workers=spec.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                # No dashboard; the scheduler's own HTTP routes on a free local port.
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                env=_worker_env(spec.workers),
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield DaskExecutor(client)
        return
    try:
        client = Client(spec.address, timeout=f"{timeout}s")
    except (OSError, TimeoutError) as e:
        raise ParameterError(
            f"{what} {spec.text}: no dask scheduler answered within {timeout:g} s "
            f"({type(e).__name__}); start one with `dask scheduler` or use local / local:N"
        ) from None
    with client:
        yield DaskExecutor(client)


__all__ = [
    "LOCAL",
    "DaskExecutor",
    "Executor",
    "InProcess",
    "Scheduler",
    "open_executor",
    "parse_scheduler",
]
