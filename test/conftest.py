"""Suite-wide settings: seeded property tests, Rerun telemetry off, ROS logs out of the tree."""

import os
import pathlib

from hypothesis import settings
import pytest


settings.register_profile('crash_analysis', derandomize=True, deadline=None, print_blob=True)
settings.load_profile('crash_analysis')

os.environ['TELEMETRY_ENABLED'] = 'false'
os.environ.setdefault('ROS_LOG_DIR', os.path.join('/tmp', 'crash_analysis-test-ros-logs'))


TEST_ROOT = pathlib.Path(__file__).resolve().parent
LAYERS = ('core', 'bag', 'ros', 'viz', 'nodes', 'cli', 'reconstruct', 'batch')


def pytest_collection_modifyitems(items: list) -> None:
    """Mark each test with the layer folder it sits in, or `package` for test/*.py."""
    for item in items:
        relative = pathlib.Path(item.fspath).resolve().relative_to(TEST_ROOT)
        layer = relative.parts[0] if len(relative.parts) > 1 else 'package'
        item.add_marker(getattr(pytest.mark, layer if layer in LAYERS else 'package'))
