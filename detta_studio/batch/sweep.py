"""A filter sweep's grid over a Ray cluster (``detta sweep ... --engine ray``).

The observations go into Ray's object store once; each task replays them for one value of the first parameter
against every value of the second (:func:`~detta_studio.evaluate.sweep.filter_sweep` on a one-row grid), and the
rows are stacked in grid order (:func:`~detta_studio.evaluate.sweep.merge_sweeps`). Every parameter pair is an
independent column of the replay, so the result is the local sweep's.
"""

from __future__ import annotations

from detta_studio.batch.cluster import TaskResources, connected, error_line, wait_all
from detta_studio.errors import DettaError


def ray_filter_sweep(observations, attribute: str, kind: str = "gh", first=None, second=None, stride: int = 1,
                     address: str | None = None, workers: int | None = None, resources: TaskResources = TaskResources(),
                     progress: bool = True) -> dict:
    """:func:`~detta_studio.evaluate.sweep.filter_sweep`'s result, computed one grid row per Ray task (see
    :func:`~detta_studio.batch.cluster.connected` for ``address`` / ``workers``)."""
    import ray

    from detta_studio.evaluate.sweep import filter_sweep, merge_sweeps, sweep_grid

    first, second = sweep_grid(kind, attribute, first, second)
    rows: list[dict | None] = [None] * len(first)
    errors: list[str] = []

    def collect(row: int, result: dict | None, error: BaseException | None) -> None:
        if error is None:
            rows[row] = result
        else:
            errors.append(f"{kind} {first[row]:g}: {error_line(error)}")

    with connected(address, workers) as cluster:
        resources = resources.on(cluster)
        shared = ray.put(observations)
        remote = ray.remote(filter_sweep)
        refs = {remote.options(**resources.options(f"detta-sweep:{kind}:{value:g}")).remote(shared, attribute, kind, [value], second, stride): row
                for row, value in enumerate(first)}
        wait_all(refs, collect, "detta sweep", "row", progress)
    if errors:
        raise DettaError(errors[0])
    return merge_sweeps(rows)
