"""One pair's query blocks on Dask distributed: the ``map_blocks`` executor of ``run``/``compare``
with ``--workers N`` or ``--scheduler tcp://...``.

:func:`vprbench.api.streaming.match_streamed` hands over one function of a query block (a
:func:`functools.partial` holding the fitted method and both feature sets) and the blocks. The
function is sent to every worker once (``scatter(..., broadcast=True)``); each block is then a task
of a few bytes that returns that block's exact top-K, and the client merges the blocks as they come
back, so the result is the one the same blocks give in this process. A memory-mapped ``.npy``
(``--dataset descriptors``) travels as its path, offset, dtype and shape and each worker maps the
file itself (the data is read from the shared page cache or file system, never pickled).

A block whose worker dies is run again (``retries``, and Dask's own rescheduling of a lost
worker's tasks); a cluster without a worker fails in bounded time with one line
(:func:`~vprbench.sweep.dask_exec.worker_layout` before the first block,
:func:`~vprbench.sweep.dask_exec.run_on_dask`'s watchdog during the run).
"""

from __future__ import annotations

import functools
import mmap
import uuid
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vprbench.api.streaming import BlockResult, block_shape, has_topk_block
from vprbench.core.errors import UserError
from vprbench.sweep.dask_exec import DEFAULT_TIMEOUT, run_on_dask, worker_layout

#: times a block is submitted again after it failed (a killed worker, a lost connection)
RETRIES = 3


def open_mapped(filename: str, dtype: str, offset: int, shape: tuple[int, ...], order: str) -> np.ndarray:
    """The read-only memory map a :class:`_MappedArray` names (run on the worker)."""
    return np.memmap(filename, dtype=np.dtype(dtype), mode="r", offset=offset, shape=shape, order=order)


@dataclass(frozen=True)
class _MappedArray:
    """Pickles as the instruction to map the file again: a worker gets the array without its bytes."""

    filename: str
    dtype: str
    offset: int
    shape: tuple[int, ...]
    order: str

    def __reduce__(self) -> tuple[Any, tuple]:
        return open_mapped, (self.filename, self.dtype, self.offset, self.shape, self.order)


def portable(x: Any) -> Any:
    """``x`` itself, or a :class:`_MappedArray` when ``x`` is a whole read-only memory-mapped file
    (``np.load(..., mmap_mode="r")``, or a same-memory view of one)."""
    if not isinstance(x, np.ndarray):
        return x
    base: Any = x
    while base is not None and not (isinstance(base, np.memmap) and isinstance(base.base, mmap.mmap)):
        base = getattr(base, "base", None)
    if base is None or not base.filename or base.mode != "r":
        return x
    same = (
        x.dtype == base.dtype
        and x.shape == base.shape
        and x.ctypes.data == base.ctypes.data
        and (x.flags.c_contiguous or x.flags.f_contiguous)
    )
    if not same:
        return x
    order = "C" if x.flags.c_contiguous else "F"
    return _MappedArray(str(base.filename), x.dtype.str, int(base.offset), tuple(x.shape), order)


def _portable_partial(fn: Callable[[slice], BlockResult]) -> Any:
    """``fn`` with its memory-mapped arguments replaced by their paths (see :func:`portable`)."""
    if not isinstance(fn, functools.partial):
        return fn
    return functools.partial(fn.func, *[portable(a) for a in fn.args], **fn.keywords)


def warm_up() -> None:
    """Import what unpickling a block's function needs (run on every worker, in the background)."""
    import vprbench.algorithms.knn  # noqa: F401
    import vprbench.api.streaming  # noqa: F401
    from vprbench.core.registry import list_methods

    list_methods()


@dataclass(frozen=True)
class Refused:
    """A block the method refused with a :class:`UserError` (returned, not raised: no retry)."""

    message: str


def score_block_task(task: tuple[Callable[[slice], BlockResult], slice]) -> BlockResult | Refused:
    """One query block on a worker: ``fn(rows)``."""
    fn, rows = task
    try:
        return fn(rows)
    except UserError as exc:
        return Refused(str(exc))


@dataclass(frozen=True)
class _Block:
    key: str
    rows: slice


class DaskBlocks:
    """The executor of one run's query blocks on a connected ``distributed.Client``.

    Without ``--blocks`` (which the runner applies itself) it chooses the blocks: one per worker
    for a method that ranks a query block itself (its nearest-neighbour search bounds its own
    memory), else the blocks of the memory budget, rounded up to a multiple of the workers.
    """

    def __init__(
        self,
        client: Any,
        timeout: float = DEFAULT_TIMEOUT,
        retries: int = RETRIES,
    ) -> None:
        self.client = client
        self.timeout = timeout
        self.retries = retries
        self.n_workers = worker_layout(client, wait_s=timeout)[0]
        # the workers import vprbench's methods now, while this process reads and extracts the pair
        workers = list(client.scheduler_info().get("workers", {}))
        self._warm = [client.submit(warm_up, pure=False, workers=[w]) for w in workers]

    def block_query(self, method: Any, n_query: int, n_ref: int) -> int:
        """Queries per block for ``method`` on ``n_query`` x ``n_ref``."""
        workers = max(1, self.n_workers)
        if has_topk_block(method):
            count = workers
        else:
            budget_blocks = -(-n_query // block_shape(n_query, n_ref)[0])
            count = -(-budget_blocks // workers) * workers
        return max(1, -(-n_query // max(1, int(count))))

    def map_blocks(self, tick: Callable[[int], None] | None = None) -> Callable[..., Iterable[BlockResult]]:
        """A ``map_blocks(fn, query_slices)`` for :func:`~vprbench.api.streaming.match_streamed`
        that calls ``tick(1)`` as each block comes back."""

        def run(fn: Callable[[slice], BlockResult], slices: Sequence[slice]) -> list[BlockResult]:
            return self._run(fn, slices, tick)

        return run

    def _run(
        self, fn: Callable[[slice], BlockResult], slices: Sequence[slice], tick: Callable[[int], None] | None
    ) -> list[BlockResult]:
        worker_layout(self.client, wait_s=self.timeout)  # a cluster left without workers: one line
        [shared] = self.client.scatter([_portable_partial(fn)], broadcast=True, hash=False)
        token = uuid.uuid4().hex[:12]
        tasks = [(_Block(f"block-{token}-{i}", rows), (shared, rows)) for i, rows in enumerate(slices)]
        results: list[BlockResult] = []
        failed: list[str] = []
        refused: list[str] = []

        def done(block: _Block, outcome: Any) -> None:
            if isinstance(outcome, Refused):
                refused.append(outcome.message)
                return
            if isinstance(outcome, dict):  # run_on_dask's record of a block that could not run
                failed.append(str(outcome.get("error", "failed")))
                return
            results.append(outcome)
            if tick is not None:
                tick(1)

        try:
            run_on_dask(
                self.client,
                tasks,
                done,
                no_worker_s=self.timeout,
                func=score_block_task,
                retries=self.retries,
            )
        finally:
            shared.release()
        if refused:
            raise UserError(refused[0])
        if failed:
            raise UserError(
                f"{len(failed)} of {len(slices)} query block(s) could not be scored on the Dask cluster "
                f"({failed[0][:200]}); nothing was written: start workers again and rerun"
            )
        return results
