"""A throwaway virtualenv holding pycrash 0.0.18, and a runner for benchmarks/pycrash_peer.py.

pycrash is GPL-3.0: it is never a dependency of crash_analysis and is never imported into the
project's own interpreter. ``ensure_pycrash_venv`` installs it into a separate virtualenv (by
default under the system temp directory) with that venv's own pip; ``run_pycrash`` runs
``pycrash_peer.py`` with the venv's python as a separate process, the cases as JSON on stdin and
the results as JSON on stdout. Standard library only.

    from benchmarks.peer_venv import ensure_pycrash_venv, run_pycrash

    python = ensure_pycrash_venv()
    if python is not None:
        results = run_pycrash(cases, python)['results']
"""

import contextlib
import fcntl
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile


PYCRASH_REQUIREMENT = 'pycrash==0.0.18'
PYCRASH_VERSION = '0.0.18'
DEFAULT_VENV = Path(tempfile.gettempdir()) / 'crash_analysis-pycrash-venv'
PEER_SCRIPT = Path(__file__).resolve().with_name('pycrash_peer.py')
INSTALL_TIMEOUT_S = 1800.0
# The venv's python runs isolated (-I: no PYTHONPATH, user site or script directory), so a
# sourced ROS or project environment cannot put other packages, or crash_analysis, before
# the venv's own.
ISOLATED = '-I'


def _venv_python(venv: Path) -> Path:
    """Return the path of a venv's python executable."""
    return venv / ('Scripts/python.exe' if os.name == 'nt' else 'bin/python')


def _clean_env() -> dict[str, str]:
    """Return the environment for the venv's processes, without the caller's Python settings."""
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTHON')}
    env['PIP_DISABLE_PIP_VERSION_CHECK'] = '1'
    # One core for pycrash's numpy, as the project's benchmarks pin their own.
    for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        env.setdefault(var, '1')
    return env


def _installed_version(python: Path) -> str | None:
    """Return the pycrash version installed for python, None if there is none."""
    if not python.exists():
        return None
    probe = subprocess.run(
        [
            str(python),
            ISOLATED,
            '-c',
            'import importlib.metadata as m; print(m.version("pycrash"))',
        ],
        capture_output=True,
        text=True,
        env=_clean_env(),
        check=False,
    )
    return probe.stdout.strip() if probe.returncode == 0 else None


def _run_step(command: list[str], what: str) -> bool:
    """Run one setup command; on failure print what failed and its output to stderr."""
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            env=_clean_env(),
            timeout=INSTALL_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as error:
        print(f'peer_venv: {what} failed: {error}', file=sys.stderr)
        return False
    if done.returncode != 0:
        tail = '\n'.join((done.stdout + done.stderr).strip().splitlines()[-20:])
        print(
            f'peer_venv: {what} failed (exit {done.returncode}):\n{tail}',
            file=sys.stderr,
        )
        return False
    return True


@contextlib.contextmanager
def _lock(venv: Path):
    """Hold an exclusive lock next to the venv while it is made (two benchmarks at once)."""
    venv.parent.mkdir(parents=True, exist_ok=True)
    with open(venv.parent / f'{venv.name}.lock', 'w') as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def ensure_pycrash_venv(path: Path | None = None) -> Path | None:
    """Make (if missing) a throwaway venv with pycrash 0.0.18; return its python, or None.

    Args:
        path: the venv directory; default ``<system temp dir>/crash_analysis-pycrash-venv``.
            An existing venv there is reused (pycrash is installed into it if it lacks
            0.0.18); a directory there that is not a venv is left alone.

    Returns:
        The venv's python executable, or None (with the reason on stderr) when the venv
        cannot be made or pycrash cannot be installed, e.g. without network access.
    """
    venv = Path(path) if path is not None else DEFAULT_VENV
    python = _venv_python(venv)
    if _installed_version(python) == PYCRASH_VERSION:
        return python
    with _lock(venv):
        if _installed_version(python) == PYCRASH_VERSION:  # made while we waited
            return python
        if not python.exists():
            if venv.exists() and any(venv.iterdir()):
                print(
                    f'peer_venv: {venv} exists and is not a virtualenv; not touching it',
                    file=sys.stderr,
                )
                return None
            if not _run_step([sys.executable, '-m', 'venv', str(venv)], f'python -m venv {venv}'):
                return None
        install = [str(python), ISOLATED, '-m', 'pip', 'install', '--quiet', PYCRASH_REQUIREMENT]
        if not _run_step(install, f'pip install {PYCRASH_REQUIREMENT} into {venv}'):
            return None
    version = _installed_version(python)
    if version != PYCRASH_VERSION:
        print(f'peer_venv: {venv} has pycrash {version}, not {PYCRASH_VERSION}', file=sys.stderr)
        return None
    return python


def run_pycrash(cases: list[dict], python: Path, *, timeout_s: float | None = None) -> dict:
    """Run pycrash_peer.py with the venv's python on cases; return its parsed JSON output.

    Args:
        cases: run-out cases in SI units and the REP 103 frame (see pycrash_peer.py).
        python: the venv's python, from ensure_pycrash_venv.
        timeout_s: give up after this long (pycrash takes some 20-40 ms per time step).

    Returns:
        ``{'pycrash_version': ..., 'model': ..., 'results': [...]}``, one result per case.

    Raises:
        RuntimeError: the peer failed, timed out or printed no JSON; its stderr is included.
    """
    command = [str(python), ISOLATED, str(PEER_SCRIPT)]
    try:
        done = subprocess.run(
            command,
            input=json.dumps(cases),
            capture_output=True,
            text=True,
            env=_clean_env(),
            timeout=timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired as error:
        stderr = error.stderr.decode() if isinstance(error.stderr, bytes) else error.stderr
        raise RuntimeError(
            f'pycrash peer timed out after {timeout_s} s:\n{stderr or ""}'
        ) from None
    if done.returncode != 0:
        raise RuntimeError(f'pycrash peer failed (exit {done.returncode}):\n{done.stderr}')
    try:
        output = json.loads(done.stdout)
    except json.JSONDecodeError as error:
        raise RuntimeError(
            f'pycrash peer printed no JSON ({error}):\n{done.stdout[-2000:]}\n{done.stderr}'
        ) from None
    if len(output.get('results', ())) != len(cases):
        raise RuntimeError(f'pycrash peer returned no result for every case:\n{done.stderr}')
    return output
