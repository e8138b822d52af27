"""Ray: connecting (one code path for a new local cluster and an existing one), declared task resources, and
waiting for tasks with a progress bar (Ctrl-C cancels what is still running).

``address=None`` starts a new local cluster of ``workers`` CPUs (default: this machine's) and shuts it down at the
end; ``"auto"`` (the cluster ``ray start`` runs on this machine), ``"HOST:PORT"`` (its GCS) or
``"ray://HOST:PORT"`` (Ray Client) join an existing one, whose nodes must have detta-studio installed. When this
process is already connected (a library user, a test), that connection is used as it is.

Ray's token authentication (Ray 2.60 turns it on for every local cluster ``ray.init()`` starts, creating
``~/.ray/auth_token``, and for ``ray start --head`` when a token exists): ``auto`` finds
``~/.ray/auth_token`` itself; an explicit address (``HOST:PORT``, ``ray://``, or ``RAY_ADDRESS``) needs
``RAY_AUTH_MODE=token`` and the token (``RAY_AUTH_TOKEN``, ``RAY_AUTH_TOKEN_PATH`` or ``~/.ray/auth_token``).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from detta_studio.errors import DettaError

CANCEL_GRACE_S = 0.02
"""On Ctrl-C, how long tasks that are just ending get to report before the rest are cancelled, s."""


@dataclass(frozen=True)
class TaskResources:
    """What each task declares to Ray's scheduler: CPUs, memory (MB), GPUs (None = a share of the cluster's GPUs
    that lets every CPU slot run: GPUs / CPUs × ``cpus``, 0 without GPUs); ``retries``: re-runs after the worker
    or its node died (a task that raises is not retried: the same input would fail again)."""

    cpus: float = 1.0
    memory_mb: float = 1500.0
    gpus: float | None = None
    retries: int = 3

    @property
    def threads(self) -> int:
        """The threads each of a task's thread pools may use: its whole declared CPUs (at least 1)."""
        return max(1, int(self.cpus))

    def on(self, cluster: dict) -> TaskResources:
        """These resources with the GPU share decided for ``cluster`` (its ``ray.cluster_resources()``)."""
        if self.gpus is not None:
            return self
        share = cluster.get("GPU", 0.0) / max(cluster.get("CPU", 1.0), 1.0) * self.cpus
        return TaskResources(self.cpus, self.memory_mb, share, self.retries)

    def options(self, name: str) -> dict:
        """``.options(...)`` of one task called ``name`` (shown as the worker's process title, ``ray::NAME``)."""
        return {"name": name, "num_cpus": self.cpus, "memory": int(self.memory_mb * 2**20), "num_gpus": self.gpus or 0.0,
                "max_retries": self.retries, "retry_exceptions": False}


CLIENT_ATTEMPTS = 3
"""Connection attempts to a ``ray://`` address. Ray Client's server starts a process per client, and that start
fails now and then (Ray issue 63202, open in 2.60: a fork racing gRPC's threads; "Initialization failure from
server"); a new attempt starts a new one."""


def _join(address: str, options: dict) -> None:
    """``ray.init`` on an existing cluster, with :data:`CLIENT_ATTEMPTS` for a Ray Client address."""
    import ray

    attempts = CLIENT_ATTEMPTS if address.startswith("ray://") else 1
    for attempt in range(1, attempts + 1):
        try:
            ray.init(address=address, **options)
            return
        except ConnectionAbortedError:  # the server's process for this client did not start (Ray disconnected)
            if attempt == attempts:
                raise


@contextlib.contextmanager
def connected(address: str | None = None, workers: int | None = None) -> Iterator[dict]:
    """Connects to Ray for the ``with`` block; yields the cluster's resources (``{"CPU": n, ...}``)."""
    import ray

    if address and workers:
        raise DettaError("--workers sizes a new local cluster; an existing cluster (--address) has its own size")
    if workers is not None and workers < 1:
        raise DettaError("--workers must be >= 1")
    if ray.is_initialized():
        yield ray.cluster_resources()
        return
    options = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.ERROR}
    try:
        if address:
            _join(address, options)
        else:
            # Ray runs its workers 15 nice levels below the driver by default; on a machine shared with other work
            # that starves the pipeline. A local cluster's workers get the driver's priority instead.
            ray.init(address="local", num_cpus=workers or os.cpu_count(), _system_config={"worker_niceness": 0}, **options)
    except (ConnectionError, ValueError, RuntimeError) as error:
        hint = ""
        if address and address != "auto" and "RAY_AUTH_MODE" not in os.environ:
            hint = " (a cluster with token authentication needs RAY_AUTH_MODE=token and its token, see README)"
        lines = [line.strip() for line in str(error).splitlines() if line.strip()][:2]  # e.g. "...from server:" + why
        raise DettaError(f"ray at {address or 'a new local cluster'}: {' '.join(lines)}{hint}") from None
    try:
        yield ray.cluster_resources()
    finally:
        ray.shutdown()


def error_line(error: BaseException) -> str:
    """One line saying why a task failed: the task's own error (a DettaError's message as it is), or what Ray
    reports (the worker died after its retries, the task was cancelled)."""
    import ray.exceptions

    if isinstance(error, ray.exceptions.RayTaskError):
        cause = error.cause
        text = str(cause) if isinstance(cause, DettaError) else f"{type(cause).__name__}: {cause}"
    elif isinstance(error, ray.exceptions.TaskCancelledError):
        text = "cancelled"
    elif isinstance(error, (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError)):
        text = f"the worker died and the retries are used up ({type(error).__name__})"
    else:
        text = f"{type(error).__name__}: {error}"
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    return lines[0] if lines else type(error).__name__


def wait_all(refs: dict, on_result: Callable[[object, object, BaseException | None], None], desc: str, unit: str,
             progress: bool = True) -> None:
    """Waits for every task of ``refs`` (object ref → key), calling ``on_result(key, value, error)`` as each ends,
    in the order they end (``error``: the RayError, value None). A progress bar counts finished tasks.

    On Ctrl-C (KeyboardInterrupt) the unfinished tasks are cancelled (``force``: their workers are killed, as the
    pipeline has no cancellation points), the cancellations are awaited so no worker still writes, and the
    KeyboardInterrupt is raised again."""
    import ray

    from detta_studio.progress import progress as progress_bar

    pending = list(refs)
    with progress_bar(desc=desc, total=len(pending), unit=unit, enabled=progress) as bar:
        def collect(timeout_s: float) -> list:
            """Handles the tasks that end within ``timeout_s``; returns the others."""
            done, rest = ray.wait(pending, num_returns=len(pending), timeout=timeout_s)
            for ref in done:
                try:
                    value, error = ray.get(ref), None
                except ray.exceptions.RayError as failure:
                    value, error = None, failure
                on_result(refs[ref], value, error)
                bar.update(1)
            return rest

        try:
            while pending:
                # Whatever is ready within half a second (short waits let Ctrl-C through; one call per wait, not per task).
                pending = collect(0.5)
        except KeyboardInterrupt:
            # A task whose reply is on its way when it is cancelled can crash Ray's driver ("Tried to complete task
            # that was not pending", a race in Ray's core worker): tasks that end within the grace period are
            # collected as finished, only the others cancelled.
            with contextlib.suppress(KeyboardInterrupt):
                pending = collect(CANCEL_GRACE_S)
            for ref in pending:
                ray.cancel(ref, force=True)
            if pending:
                ray.wait(pending, num_returns=len(pending), timeout=60.0)
            raise
