"""Connecting to Ray: a local cluster on this machine, or an existing one by its address.

`LOCAL` starts a cluster of this machine's CPUs (or `workers` of them) bound to the loopback
interface; any other address is passed to `ray.init`: `auto` (the cluster this machine belongs
to), `HOST:PORT` (its GCS) or `ray://HOST:10001` (Ray Client). Usage statistics are off unless
the environment says otherwise (`RAY_USAGE_STATS_ENABLED`), and the dashboard starts only when
asked, on 127.0.0.1. The cluster's workers import `crash_analysis` themselves: on a remote
cluster the same version must be installed on every node (each result row names the version
that computed it).
"""

from collections.abc import Iterator
import contextlib
import logging
import os
from typing import Any

from crash_analysis.core.errors import CommandError


LOCAL = 'local'
LOOPBACK = '127.0.0.1'


def ray_module() -> Any:
    """Import Ray with usage statistics off by default; say how to install it if missing."""
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    try:
        import ray
    except ImportError:
        raise CommandError(
            "Ray is not installed: pip install 'crash_analysis[batch]' "
            "(or pip install 'ray[data]' pyarrow)"
        ) from None
    return ray


def check_options(address: str, workers: int | None) -> None:
    """Refuse a cluster size that is not a count, or one given for a cluster that has its own."""
    if workers is not None and workers < 1:
        raise CommandError(f'--workers must be >= 1, got {workers}')
    if workers is not None and address != LOCAL:
        raise CommandError(
            f'--workers {workers} sizes a local cluster; the cluster at {address!r} has its own'
        )


@contextlib.contextmanager
def connected(
    address: str = LOCAL, *, workers: int | None = None, dashboard: bool = False
) -> Iterator[Any]:
    """Connect to (or start) the cluster for the block; yield the `ray` module."""
    check_options(address, workers)
    ray = ray_module()
    options: dict[str, Any] = {
        'logging_level': logging.WARNING,
        'include_dashboard': dashboard,
    }
    if address == LOCAL:
        # address='local' starts a new cluster even when `ray start` left one on this machine
        # (a bare ray.init() would join that one).
        options |= {'address': 'local', 'num_cpus': workers, '_node_ip_address': LOOPBACK}
        if dashboard:
            options['dashboard_host'] = LOOPBACK
    else:
        options['address'] = address
        options.pop('include_dashboard')  # the cluster's own
    try:
        ray.init(**options)
    except (ConnectionError, RuntimeError, ValueError) as error:
        raise CommandError(f'cannot connect to the Ray cluster at {address!r}: {error}') from None
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_cpus(ray: Any) -> int:
    """Return the CPUs of the connected cluster (at least 1)."""
    return max(1, int(ray.cluster_resources().get('CPU', 1)))
