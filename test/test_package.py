"""The package contract: versions agree, `ros2 run` finds the executables, nodes start and stop."""

import ast
import os
import re
import signal
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest
from ros_graph import installed_executable, lease_test_domain, probe, REPO, ros_environment, stop


DOMAIN_ID = lease_test_domain()
EXECUTABLES = ('solver', 'solver_managed', 'scenario', 'recorder', 'replay')


def _setup_py_version() -> str:
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'version':
            return node.value.value
    raise AssertionError('setup.py has no version=')


def test_package_xml_and_setup_py_carry_the_same_version():
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    msgs = ElementTree.parse(REPO / 'msg_defs' / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('version') == _setup_py_version()
    assert msgs.findtext('version') == root.findtext('version')
    assert root.findtext('export/build_type') == 'ament_python'
    assert msgs.findtext('export/build_type') == 'ament_cmake'


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    text = (REPO / 'setup.cfg').read_text()
    assert re.search(r'^install_scripts=\$base/lib/crash_analysis$', text, re.M)
    assert re.search(r'^script_dir=\$base/lib/crash_analysis$', text, re.M)


def test_ament_index_resolves_the_package_and_its_executables():
    prefix = get_package_prefix('crash_analysis')
    assert os.path.isfile(
        os.path.join(get_package_share_directory('crash_analysis'), 'package.xml')
    )
    for name in EXECUTABLES:
        path = installed_executable(name)
        assert str(path).startswith(prefix)
        assert path.is_file() and os.access(path, os.X_OK), path
    assert get_package_prefix('crash_analysis_msgs')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_installed_solver_joins_the_graph_and_exits_0_on_signal(sig):
    process = subprocess.Popen(
        [str(installed_executable('solver'))],
        env=ros_environment(DOMAIN_ID),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with probe(DOMAIN_ID) as graph:
            seen = graph.spin_until(lambda: 'solver' in graph.node_names(), timeout_s=20.0)
        assert seen, 'the solver node never appeared on the graph'
    finally:
        code = stop(process, sig)
    stderr = process.stderr.read()
    assert code == 0, stderr
    assert 'Traceback' not in stderr


# Runs main() of an executable with Node.create_publisher wrapped so that the first call
# raises the signal on the process and gives a handler time to act (rclpy's shuts the context
# down from another thread; the solver's own sets a flag at once): the signal lands,
# deterministically, while the node is being built.
_SIGNAL_DURING_START_UP = """
import os, signal, sys, time
import rclpy
from rclpy.node import Node
import importlib
module = importlib.import_module(sys.argv[1])
signal_number = int(sys.argv[2])
original = Node.create_publisher
def create_publisher(self, *args, **kwargs):
    if not getattr(Node, 'signalled', False):
        Node.signalled = True
        os.kill(os.getpid(), signal_number)
        deadline = time.monotonic() + 0.5
        while rclpy.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
    return original(self, *args, **kwargs)
Node.create_publisher = create_publisher
sys.argv = sys.argv[:1]
sys.exit(module.main([]))
"""


@pytest.mark.parametrize(
    'module',
    [
        'crash_analysis.nodes.solver',
        'crash_analysis.nodes.solver_managed',
        'crash_analysis.nodes.scenario_player',
    ],
)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_while_the_node_is_being_built_exits_0(module, sig, tmp_path):
    command = [sys.executable, '-c', _SIGNAL_DURING_START_UP, module, str(int(sig))]
    result = subprocess.run(
        command,
        env=ros_environment(DOMAIN_ID),
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr


def test_importing_the_package_does_not_import_rclpy():
    code = (
        'import sys, crash_analysis, crash_analysis.core.impact, '
        'crash_analysis.core.contact.detector; '
        'print(sorted(m for m in ("rclpy", "mcap", "rerun") if m in sys.modules))'
    )
    out = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout
    assert out.strip() == '[]'


PACKAGE = REPO / 'crash_analysis'
# Which layers each layer may import (the direction of the arrows: cli -> nodes -> ros, viz,
# bag -> core; cli -> reconstruct (scipy, matplotlib) -> bag, core; cli -> batch (Ray) -> core;
# the main job starts and listens to nodes).
LAYERS_BELOW = {
    'core': {'core'},
    'batch': {'core', 'batch'},
    'bag': {'core', 'bag'},
    'reconstruct': {'core', 'bag', 'reconstruct'},
    'ros': {'core', 'bag', 'ros'},
    'viz': {'core', 'bag', 'ros', 'viz'},
    'nodes': {'core', 'bag', 'ros', 'viz', 'nodes'},
    'cli': {'core', 'bag', 'ros', 'viz', 'nodes', 'reconstruct', 'batch', 'cli'},
}


def _imports(path) -> list[tuple[str, int]]:
    """Return (module, line) of every import of path, relative imports resolved."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f'{path}:{node.lineno}: relative import'
            found.append((node.module, node.lineno))
    return found


def _layer_files(layer: str) -> list:
    return sorted((PACKAGE / layer).rglob('*.py'))


def test_every_module_sits_in_a_layer():
    top = sorted(p.name for p in PACKAGE.glob('*.py'))
    assert top == ['__init__.py', '__main__.py'], top
    assert sorted(
        p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != '__pycache__'
    ) == sorted(LAYERS_BELOW)


def _commands() -> dict[str, tuple[str, str, str]]:
    """Return COMMANDS of __main__.py, read from its source."""
    tree = ast.parse((PACKAGE / '__main__.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', None) == 'COMMANDS':
            return ast.literal_eval(node.value)
    raise AssertionError('crash_analysis/__main__.py has no COMMANDS')


def test_the_top_modules_import_only_the_core_and_commands_live_in_cli():
    # __init__ and __main__ load no layer but core at import: a command's module is imported by
    # name (importlib) only when it runs, and every command lives in cli/.
    for name in ('__init__.py', '__main__.py'):
        wrong = [
            f'{name}:{line}: {module}'
            for module, line in _imports(PACKAGE / name)
            if module.startswith('crash_analysis.') and module.split('.')[1] != 'core'
        ]
        assert not wrong, wrong
    for command, (module, function, _) in _commands().items():
        parts = module.split('.')
        assert parts[:2] == ['crash_analysis', 'cli'], f'{command}: {module} is not in cli/'
        path = PACKAGE.joinpath(*parts[1:]).with_suffix('.py')
        defined = {
            n.name for n in ast.parse(path.read_text()).body if isinstance(n, ast.FunctionDef)
        }
        assert function in defined, f'{command}: {module} defines no {function}()'


_RCLPY_AFTER = """
import sys
from crash_analysis.__main__ import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print('rclpy imported' if 'rclpy' in sys.modules else 'rclpy not imported', file=sys.stderr)
"""


@pytest.mark.parametrize(
    'argv',
    [
        ['--help'],
        ['solve', '--help'],
        ['runout', '--help'],
        ['recover', '--help'],
        ['view', '--help'],
    ],
    ids=' '.join,
)
def test_help_and_solve_import_no_rclpy(argv):
    result = subprocess.run(
        [sys.executable, '-c', _RCLPY_AFTER, *argv], capture_output=True, text=True, cwd=REPO
    )
    assert result.stderr.strip().splitlines()[-1] == 'rclpy not imported', result.stderr


@pytest.mark.parametrize('path', _layer_files('core'), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_core_imports_only_numpy_and_the_stdlib(path):
    allowed = set(sys.stdlib_module_names) | {'numpy', 'crash_analysis'}
    outside = {module for module, _ in _imports(path) if module.split('.')[0] not in allowed}
    assert not outside, f'{path.relative_to(REPO)} imports {sorted(outside)}'


@pytest.mark.parametrize('layer', sorted(LAYERS_BELOW))
def test_each_layer_imports_only_the_layers_below_it(layer):
    wrong = []
    for path in _layer_files(layer):
        for module, line in _imports(path):
            parts = module.split('.')
            if (
                parts[0] == 'crash_analysis'
                and len(parts) > 1
                and parts[1] not in LAYERS_BELOW[layer]
            ):
                wrong.append(f'{path.relative_to(REPO)}:{line}: {module}')
    assert not wrong, '\n'.join(wrong)


@pytest.mark.parametrize('layer', ['core', 'bag', 'viz', 'cli'])
def test_only_nodes_and_ros_import_rclpy(layer):
    users = [
        f'{path.relative_to(REPO)}:{line}'
        for path in _layer_files(layer)
        for module, line in _imports(path)
        if module.split('.')[0] == 'rclpy'
    ]
    assert not users, users


def test_the_code_passes_the_linter():
    ruff = os.path.join(os.path.dirname(sys.executable), 'ruff')
    result = subprocess.run(
        [ruff, 'check', '--no-cache', '.'], cwd=REPO, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


_EVERY_MODULE = """
import importlib, pkgutil, sys
import crash_analysis
names = [m.name for m in pkgutil.walk_packages(crash_analysis.__path__, 'crash_analysis.')]
for name in names:
    if name != 'crash_analysis.__main__':
        importlib.import_module(name)
print(len(names), sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))
"""


def test_importing_every_module_of_the_package_imports_no_ray():
    # Ray is an optional extra: it is imported only when a batch actually runs.
    result = subprocess.run(
        [sys.executable, '-c', _EVERY_MODULE], capture_output=True, text=True, cwd=REPO
    )
    assert result.returncode == 0, result.stderr
    count, imported = result.stdout.split(' ', 1)
    assert int(count) > 100 and imported.strip() == '[]', result.stdout
