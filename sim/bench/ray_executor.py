"""Run benchmark episodes on a Ray cluster (optional extra ``ray``) behind the Executor interface.

Records are identical to the process pool's: each episode is seeded from its id alone, and every
worker writes its record atomically to the shared output directory (a path all nodes must see).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, Future
from typing import Any


class RayExecutor(Executor):
    """``submit`` sends the call to a Ray worker; results come back as concurrent.futures Futures."""

    def __init__(self, address: str | None, max_workers: int) -> None:
        try:
            import ray
        except ImportError as err:
            raise RuntimeError("--executor ray needs the optional extra: pip install -e '.[ray]'") from err
        self._ray = ray
        self._owns_runtime = not ray.is_initialized()
        if self._owns_runtime:
            kwargs: dict[str, Any] = {"address": address} if address else {"num_cpus": max_workers}
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        self._remote: dict[Callable[..., Any], Any] = {}

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        remote = self._remote.get(fn)
        if remote is None:
            remote = self._remote[fn] = self._ray.remote(fn)
        return remote.remote(*args, **kwargs).future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._owns_runtime and self._ray.is_initialized():
            self._ray.shutdown()


def ray_executor_factory(address: str | None) -> Callable[[int], Executor]:
    return lambda workers: RayExecutor(address, workers)
