"""A secondary impact on the live graph: the run-out of one impact carries a car into a third.

Car a runs at 15 m/s into the back of car b, which stands 1.5 m behind car c (all in a row,
the drivers braking after the impacts). The solver solves a-b; the scenario player moves b on
its tyres from the published post-impact state; b (8.25 m/s after a central impact of equal
masses at e = 0.1) reaches c, the player waits for the solver at that new contact, and the
solver solves b-c. The main job prints the impacts and where the three cars come to rest.
"""

import re
import subprocess
import sys

from ros_graph import lease_test_domain, REPO, ros_environment


DOMAIN_ID = lease_test_domain()
CHAIN = """
name: chain
sample_rate_hz: 100.0
duration_s: 4.0
runout: {model: tyres, friction: 0.8}
vehicles:
  - {id: a, mass_kg: 1500.0, yaw_inertia_kg_m2: 2500.0, length_m: 4.5, width_m: 1.8,
     position_m: [-10.0, 0.0], yaw_rad: 0.0, velocity_mps: [15.0, 0.0], wheels: braked}
  - {id: b, mass_kg: 1500.0, yaw_inertia_kg_m2: 2500.0, length_m: 4.5, width_m: 1.8,
     position_m: [0.0, 0.0], yaw_rad: 0.0, velocity_mps: [0.0, 0.0], wheels: braked}
  - {id: c, mass_kg: 1500.0, yaw_inertia_kg_m2: 2500.0, length_m: 4.5, width_m: 1.8,
     position_m: [6.0, 0.0], yaw_rad: 0.0, velocity_mps: [0.0, 0.0], wheels: braked}
"""
PARAMETERS = """
/**:
  ros__parameters:
    vehicle_ids: [a, b, c]
    model: smooth
    restitution: 0.1
"""


def test_a_run_out_into_a_third_car_is_a_second_impact_on_the_live_graph(tmp_path):
    scenario = tmp_path / 'chain.yaml'
    scenario.write_text(CHAIN)
    parameters = tmp_path / 'chain_solver.yaml'
    parameters.write_text(PARAMETERS)
    result = subprocess.run(
        [
            sys.executable,
            '-m',
            'crash_analysis',
            'main',
            '--scenario',
            str(scenario),
            '--params',
            str(parameters),
            '--rate',
            '1',
            '--no-record',
            '--domain-id',
            str(DOMAIN_ID),
        ],
        cwd=REPO,
        env=ros_environment(DOMAIN_ID),
        capture_output=True,
        text=True,
        timeout=300,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    count = int(re.search(r'main: (\d+) impact result\(s\)', result.stdout)[1])
    assert count >= 2, output
    assert 'impact 0 a-b at' in result.stderr and 'impact 1 b-c at' in result.stderr, output
    assert 'no solver answered' not in result.stderr, output
    rest = {
        match['id']: float(match['x'])
        for match in re.finditer(r'^  (?P<id>[abc]) +(?P<x>-?\d+\.\d+)', result.stdout, re.M)
    }
    # c, pushed by b, ends beyond where it stood; b stays behind it.
    assert set(rest) == {'a', 'b', 'c'}, result.stdout
    assert rest['c'] > 6.0 and rest['b'] < rest['c'] and rest['a'] < rest['b'], result.stdout
