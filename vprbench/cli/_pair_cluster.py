"""``--blocks`` and, for ``run``, ``--workers``/``--scheduler``: one pair's queries split into
blocks, scored in this process or on Dask workers (:mod:`vprbench.sweep.dask_pair`)."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Callable, Iterator

import click

from vprbench.core.errors import UserError


def blocks_option(func: Callable) -> Callable:
    """``--blocks Q``: split the queries into Q blocks (tasks on the workers)."""
    return click.option(
        "--blocks",
        type=click.IntRange(min=1),
        metavar="Q",
        help="Split the queries into Q blocks, each ranked over every reference (S streamed, each "
        "query's top-K kept); with --workers/--scheduler each block is a task on a Dask worker. "
        "Default with a cluster: one block per worker for descriptor methods, else the blocks of "
        "the memory budget.",
    )(func)


def pair_cluster_options(func: Callable) -> Callable:
    """``run``'s ``--workers``, ``--scheduler``, ``--scheduler-timeout`` and ``--blocks``."""
    func = blocks_option(func)
    func = click.option(
        "--scheduler-timeout",
        type=click.FloatRange(min=0.1, max=3600),
        metavar="SECONDS",
        help="How long to wait for the --scheduler to answer and to have a worker (default 10).",
    )(func)
    func = click.option(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="Score the query blocks on an existing Dask cluster (`dask scheduler`, `dask worker`).",
    )(func)
    return click.option(
        "--workers",
        type=click.IntRange(min=1),
        help="Score the query blocks on a local Dask cluster of N worker processes.",
    )(func)


def check_split(
    stream: bool | None,
    blocks: int | None,
    workers: int | None,
    scheduler: str | None,
    names: list[str] = (),
) -> None:
    """``--no-stream`` with a split pair, ``--workers`` with ``--scheduler``, or a method in
    ``names`` that cannot split its queries: one line."""
    if workers is not None and scheduler:
        raise UserError("--workers starts a local cluster and --scheduler names one: give one of them")
    if stream is False and (blocks is not None or workers is not None or scheduler):
        raise UserError(
            "--no-stream holds S whole, but --blocks/--workers/--scheduler split the queries into "
            "blocks (S streamed): drop one of them"
        )
    if blocks is not None or workers is not None or scheduler:
        from vprbench.api.streaming import check_can_split
        from vprbench.core.registry import method_class

        for name in names:
            check_can_split(method_class(name))


@contextmanager
def pair_executor(workers: int | None, scheduler: str | None, timeout: float | None) -> Iterator[Any]:
    """A :class:`~vprbench.sweep.dask_pair.DaskBlocks` on the cluster asked for, or None."""
    if workers is None and not scheduler:
        yield None
        return
    from vprbench.sweep.dask_exec import DEFAULT_TIMEOUT, dask_client
    from vprbench.sweep.dask_pair import DaskBlocks

    wait = DEFAULT_TIMEOUT if timeout is None else timeout
    with dask_client(workers, scheduler, wait) as client:
        yield DaskBlocks(client, timeout=wait)
