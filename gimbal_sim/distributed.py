"""Batches as Ray tasks (the ``distributed`` extra), for sweeps and tuning generations.

Only this module imports Ray, and only when a run asks for it (``--ray``):
without it everything runs in-process. A batch's results do not depend on
where it runs, nor on how a population is split into tasks (each gimbal draws
only from its own seed), so a run on a cluster equals the in-process run.
"""

from __future__ import annotations

import functools
import itertools
import socket
from collections.abc import Callable, Sequence
from typing import Any
from urllib.parse import urlsplit

from gimbal_sim.validation import SpecError

PROBE_TIMEOUT = 3.0
"""s: how long to wait for a cluster address to answer before refusing it."""

AUTO = "auto"
"""``--ray auto``: the Ray cluster running on this machine, else a new local one."""


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SpecError(
            "--ray needs Ray: pip install 'gimbal-sim[distributed]' (or pip install ray)"
        ) from None
    return ray


def _probe(address: str) -> None:
    """Refuse, within :data:`PROBE_TIMEOUT`, an address no server answers on.

    ``ray.init`` itself retries an unreachable address for a long time.
    """
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if not host or port is None:
        raise SpecError(f"--ray {address!r}; allowed: auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT):
            pass
    except OSError as err:
        raise SpecError(
            f"--ray {address!r}: no Ray cluster answers there ({err.strerror or err}); "
            "start one with `ray start --head` and give the address it prints"
        ) from None


def connect(address: str) -> Any:
    """The ``ray`` module, connected to ``address`` (or to the session already open)."""
    if address != AUTO:
        _probe(address)
    ray = _import_ray()
    if not ray.is_initialized():
        if address == AUTO:
            ray.init(include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    return ray


def cluster_cpus(ray: Any) -> int:
    """CPUs the cluster offers (at least 1)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def ray_map(address: str, function: Callable[..., Any], calls: Sequence[tuple]) -> list[Any]:
    """``[function(*args) for args in calls]``, each call a Ray task, results in order."""
    ray = connect(address)
    task = _remote(ray, function)
    return ray.get([task.remote(*args) for args in calls])


@functools.cache
def _remote(ray: Any, function: Callable[..., Any]) -> Any:
    """``function`` as a Ray remote function, made once per function (each is exported once)."""
    return ray.remote(function)


def split(count: int, parts: int) -> list[slice]:
    """``range(count)`` in at most ``parts`` contiguous, near-equal slices."""
    parts = max(1, min(parts, count))
    edges = [round(i * count / parts) for i in range(parts + 1)]
    return [slice(a, b) for a, b in itertools.pairwise(edges)]
