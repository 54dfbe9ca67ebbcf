"""Apply one function to many items, in a plain loop or as Ray tasks, results in item order.

A task is `function(item, shared)`: `shared` (the options, the fitted problem) goes to the
object store once and every task reads it from there. Ray retries a task whose worker died
(`max_retries`; a killed worker process, a lost node) and keeps each task's one result, so
every item has exactly one result. A task that still fails, or raises, gives a `Failed` with
the reason in place of its result. At most `window` tasks are submitted ahead of the results
(by default four per CPU of the cluster), so a million items never sit in the scheduler at once.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from crash_analysis.batch.cluster import cluster_cpus


MAX_RETRIES = 3  # Ray's default for tasks whose worker died
TASKS_PER_CPU = 4

Item = TypeVar('Item')


@dataclass(frozen=True)
class Failed:
    """An item whose task failed for good: the reason, one line."""

    reason: str


def map_local(
    function: Callable[[Item, Any], Any],
    items: Sequence[Item],
    shared: Any,
    done: Callable[[int], None] | None = None,
) -> list[Any]:
    """Return `function(item, shared)` of every item, one after the other in this process.

    `done(i)` is called as item i finishes.
    """
    results = []
    for index, item in enumerate(items):
        results.append(function(item, shared))
        if done is not None:
            done(index)
    return results


def map_on_ray(
    ray: Any,
    function: Callable[[Item, Any], Any],
    items: Sequence[Item],
    shared: Any,
    done: Callable[[int], None] | None = None,
    *,
    max_retries: int = MAX_RETRIES,
    window: int | None = None,
) -> list[Any]:
    """Return `function(item, shared)` of every item run as Ray tasks (or `Failed`), in order.

    `done(i)` is called as item i finishes (in the order they finish).
    """
    remote = ray.remote(num_cpus=1, max_retries=max_retries)(function)
    shared_ref = ray.put(shared)
    window = window or TASKS_PER_CPU * cluster_cpus(ray)
    results: list[Any] = [None] * len(items)
    pending: dict[Any, int] = {}  # object ref -> item index
    submitted = 0
    while submitted < len(items) or pending:
        while submitted < len(items) and len(pending) < window:
            pending[remote.remote(items[submitted], shared_ref)] = submitted
            submitted += 1
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            index = pending.pop(ref)
            try:
                results[index] = ray.get(ref)
            except ray.exceptions.RayError as error:
                results[index] = Failed(_reason(error))
            if done is not None:
                done(index)
    return results


def _reason(error: BaseException) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return f'{type(error).__name__}: {lines[0] if lines else "no message"}'
