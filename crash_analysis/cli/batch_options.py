"""The options that choose where batch work runs: a Ray cluster, its size, or no Ray."""

import argparse

from crash_analysis.batch.cluster import LOCAL


def add_cluster_arguments(parser: argparse.ArgumentParser, *, default: str | None = LOCAL) -> None:
    """Add --address, --workers, --dashboard (and --local when Ray is the default)."""
    parser.add_argument(
        '--address',
        default=default,
        help=f'the Ray cluster: {LOCAL!r} (start one on this machine'
        + (', the default' if default == LOCAL else '')
        + "), 'auto', HOST:PORT or ray://HOST:10001",
    )
    parser.add_argument(
        '--workers',
        type=int,
        default=None,
        help='CPUs of a local cluster (default: all of this machine)',
    )
    parser.add_argument(
        '--dashboard',
        action='store_true',
        help="start Ray's dashboard with a local cluster (on 127.0.0.1; default: off)",
    )
    if default == LOCAL:
        parser.add_argument(
            '--local', action='store_true', help='no Ray: one recording after the other here'
        )
