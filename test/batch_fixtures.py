"""Fleets of simulated recordings for the batch tests: the paper crash at varied speeds."""

import dataclasses
from pathlib import Path
import subprocess
import sys

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.cli import scenario_runs
from crash_analysis.cli.scenario_runs import write_scenario_recording
from crash_analysis.core.impact import ImpactSettings


REPO = Path(__file__).resolve().parent.parent
SCENARIO = REPO / 'scenarios' / 'paper_crash.yaml'
SETTINGS = ImpactSettings(model='smooth', restitution=0.1)


def write_fleet(folder: Path, count: int, seed: int = 1) -> list[Path]:
    """Write `count` paper-crash runs with speeds scaled by 0.8..1.2 per vehicle; their paths."""
    return scenario_runs.write_fleet(load_scenario(SCENARIO), folder, count, SETTINGS, seed=seed)


def write_miss(path: Path) -> Path:
    """Write a run of the paper's vehicles driving apart: no impact."""
    scenario = load_scenario(SCENARIO)
    apart = tuple(
        dataclasses.replace(
            v,
            initial=dataclasses.replace(
                v.initial, velocity_mps=tuple(-c for c in v.initial.velocity_mps)
            ),
        )
        for v in scenario.vehicles
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_scenario_recording(dataclasses.replace(scenario, vehicles=apart), path, SETTINGS)
    return path


def run_command(*args: str, **options) -> subprocess.CompletedProcess:
    """Run `python -m crash_analysis ARGS` in the repository; output captured as text."""
    return subprocess.run(
        [sys.executable, '-m', 'crash_analysis', *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        **options,
    )
