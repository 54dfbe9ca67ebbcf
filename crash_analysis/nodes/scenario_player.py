"""The scenario player: plays a scenario file onto the graph as vehicle states with /clock.

Each vehicle moves freely (constant world velocity and yaw rate) until the solver publishes its
post-impact state; from then on it moves by the scenario's run-out model (`runout.model`: the
vehicle on its tyres by default, or the simple Coulomb slide) until it is at rest, and a later
post-impact state (a secondary impact) starts a new run-out. Whenever the footprints of two
vehicles come into contact (an approach, or a run-out into another vehicle) the player waits (at
most --impact-wait s of wall time) for the solver's post-impact states of both before it samples
on, so the run is the same at any rate. When no solver answers that wait, the player says so
once and waits no more at later contacts.
"""

import argparse
from dataclasses import replace
import itertools
import math
import pathlib
import sys
import time
from typing import Any

from ament_index_python.packages import get_package_share_directory
from crash_analysis_msgs.msg import VehicleProperties as VehiclePropertiesMsg
from crash_analysis_msgs.msg import VehicleState
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.core.contact import StateSample
from crash_analysis.core.contact.footprint import signed_gap_m
from crash_analysis.core.errors import CommandError, program, run_command
from crash_analysis.core.runout import free_motion, RunOut, runout_for, TyreRunOut
from crash_analysis.core.scenario import Scenario
from crash_analysis.ros.arguments import init_ros, non_ros_arguments
from crash_analysis.ros.conversion import (
    properties_msg_from_properties,
    sample_from_state_msg,
    state_msg_from_sample,
    time_msg_from_ns,
)
from crash_analysis.ros.topics import (
    CLOCK_TOPIC,
    post_impact_topic,
    properties_topic,
    state_topic,
)


NS_PER_S = 1_000_000_000
START_STAMP_NS = NS_PER_S  # ROS time 0 means "no time yet" to a node on sim time
STATE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
DEFAULT_SCENARIO = 'paper_crash.yaml'
# A pair in contact is apart again (a later contact is a new impact) once its gap exceeds the
# solver's default separation_margin (core.contact.ContactDetector).
CONTACT_RELEASE_M = 0.05
PROPERTIES_GRACE_S = 0.2


def default_scenario_path() -> pathlib.Path:
    """Return the shipped default scenario (installed share/ first, then the source tree)."""
    try:
        installed = pathlib.Path(get_package_share_directory('crash_analysis'))
        if (installed / 'scenarios' / DEFAULT_SCENARIO).exists():
            return installed / 'scenarios' / DEFAULT_SCENARIO
    except (LookupError, ValueError):
        pass
    return pathlib.Path(__file__).resolve().parent.parent / 'scenarios' / DEFAULT_SCENARIO


class ScenarioPlayer(Node):
    """Publish a scenario's vehicle states at its sample rate and follow the solver's verdicts."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        rate: float = 1.0,
        impact_wait_s: float = 2.0,
        rest_hold_s: float = 0.5,
        **kwargs: Any,
    ) -> None:
        super().__init__('scenario_player', **kwargs)
        self.scenario = scenario
        self._rate = rate
        self._impact_wait_s = impact_wait_s
        self._rest_hold_ns = round(rest_hold_s * NS_PER_S)
        self._properties = {v.properties.vehicle_id: v.properties for v in scenario.vehicles}
        self._free = {
            v.properties.vehicle_id: replace(v.initial, stamp_ns=START_STAMP_NS)
            for v in scenario.vehicles
        }
        self._runouts: dict[str, RunOut | TyreRunOut] = {}
        self._received: list[int] = []  # stamps of the post-impact states taken
        # Pairs whose footprints touch, and the stamp of the sample before the contact began.
        self._contacts: dict[tuple[str, str], int] = {}
        self._solver_silent = False  # a wait for a verdict went unanswered: wait no more
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, 10)
        self._state_pubs = {}
        self._latched = []
        for vehicle_id, properties in self._properties.items():
            self._state_pubs[vehicle_id] = self.create_publisher(
                VehicleState, state_topic(vehicle_id), STATE_QOS
            )
            publisher = self.create_publisher(
                VehiclePropertiesMsg, properties_topic(vehicle_id), LATCHED_QOS
            )
            publisher.publish(properties_msg_from_properties(properties))
            self._latched.append(publisher)
            self.create_subscription(
                VehicleState,
                post_impact_topic(vehicle_id),
                lambda msg, v=vehicle_id: self._on_post_impact(msg, v),
                LATCHED_QOS,
            )

    def _on_post_impact(self, msg: VehicleState, vehicle_id: str) -> None:
        try:
            sample = sample_from_state_msg(msg)
        except ValueError as error:
            self.get_logger().error(f'ignored post-impact state: {error}')
            return
        scenario = self.scenario
        try:
            runout = runout_for(
                sample,
                self._properties[vehicle_id],
                friction=scenario.runout_friction,
                model=scenario.runout_model,
                rolling_resistance=scenario.rolling_resistance,
                max_time_s=scenario.runout_max_time_s,
            )
        except (ValueError, RuntimeError) as error:
            self.get_logger().error(f'vehicle {vehicle_id!r}: no run-out: {error}')
            return
        self._runouts[vehicle_id] = runout
        self._received.append(sample.stamp_ns)
        rest = runout.state_at(runout.rest_ns)
        self.get_logger().info(
            f'vehicle {vehicle_id!r}: post-impact state at {sample.stamp_ns / NS_PER_S:.6f} s; '
            f'{scenario.runout_model} run-out to rest at ({rest.position_m[0]:.2f}, '
            f'{rest.position_m[1]:.2f}) m, heading {math.degrees(rest.yaw_rad):.1f} deg, '
            f'{(runout.rest_ns - sample.stamp_ns) / NS_PER_S:.2f} s after the impact'
        )

    def state_at(self, vehicle_id: str, stamp_ns: int) -> StateSample:
        """Return where the scenario puts a vehicle at stamp_ns."""
        runout = self._runouts.get(vehicle_id)
        if runout is not None and stamp_ns >= runout.start.stamp_ns:
            return runout.state_at(stamp_ns)
        return free_motion(self._free[vehicle_id], stamp_ns)

    def _track_contacts(self, states: dict[str, StateSample], previous_ns: int) -> None:
        """Note the pairs whose footprints touch at these states, and since when."""
        for a, b in itertools.combinations(states, 2):
            pose_a = (*states[a].position_m, states[a].yaw_rad)
            pose_b = (*states[b].position_m, states[b].yaw_rad)
            gap = signed_gap_m(
                self._properties[a].footprint.extents_m,
                pose_a,
                self._properties[b].footprint.extents_m,
                pose_b,
            )
            if gap <= 0.0:
                self._contacts.setdefault((a, b), previous_ns)
            elif gap > CONTACT_RELEASE_M:
                self._contacts.pop((a, b), None)

    def _overlapping_unresolved(self, states: dict[str, StateSample]) -> bool:
        """Return True while a contact has no post-impact state of both vehicles since it began."""
        for pair, since_ns in self._contacts.items():
            if not all(
                v in self._runouts and self._runouts[v].start.stamp_ns > since_ns for v in pair
            ):
                return True
        return False

    def wait_for_solver(
        self, executor: SingleThreadedExecutor, timeout_s: float, *, subscribers: int = 1
    ) -> bool:
        """Spin until every state and properties topic has that many subscribers (or timeout_s).

        The properties are latched: a subscriber gets them when it matches, but a fast player
        (--rate 0) could otherwise publish the first states before the solver has the
        properties, and the solver drops states of vehicles it knows nothing of. So the player
        also waits for the properties topics to match, then PROPERTIES_GRACE_S for delivery.
        """
        deadline = time.monotonic() + timeout_s
        publishers = [*self._state_pubs.values(), *self._latched]
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= subscribers for p in publishers):
                grace = time.monotonic() + PROPERTIES_GRACE_S
                while time.monotonic() < grace:
                    executor.spin_once(timeout_sec=0.02)
                return True
            executor.spin_once(timeout_sec=0.05)
        return False

    def play(self, executor: SingleThreadedExecutor) -> int:
        """Publish the whole scenario; return the number of samples per vehicle published."""
        period_ns = self.scenario.sample_period_ns
        end_ns = START_STAMP_NS + round(self.scenario.duration_s * NS_PER_S)
        wall_start = time.monotonic()
        frame = self.scenario.world_frame
        steps = 0
        for stamp_ns in range(START_STAMP_NS, end_ns + 1, period_ns):
            steps += 1
            states = {v: self.state_at(v, stamp_ns) for v in self._state_pubs}
            self._clock_pub.publish(Clock(clock=time_msg_from_ns(stamp_ns)))
            for vehicle_id, sample in states.items():
                self._state_pubs[vehicle_id].publish(state_msg_from_sample(sample, frame))
            self._track_contacts(states, stamp_ns - period_ns)
            if self._overlapping_unresolved(states):
                self._await_verdict(executor, states)
            if self._all_at_rest(stamp_ns):
                break
            if self._rate > 0.0:
                due = wall_start + (stamp_ns + period_ns - START_STAMP_NS) / NS_PER_S / self._rate
                while (remaining := due - time.monotonic()) > 0.0:
                    executor.spin_once(timeout_sec=remaining)
            else:
                executor.spin_once(timeout_sec=0.0)
        return steps

    def _await_verdict(
        self, executor: SingleThreadedExecutor, states: dict[str, StateSample]
    ) -> None:
        if self._solver_silent:
            return
        # The wait is for the solver: a post-impact state that arrives (and the run-out the
        # player computes from it, which may take a moment) restarts it.
        deadline = time.monotonic() + self._impact_wait_s
        while time.monotonic() < deadline and self._overlapping_unresolved(states):
            received = len(self._received)
            executor.spin_once(timeout_sec=0.01)
            if len(self._received) != received:
                deadline = time.monotonic() + self._impact_wait_s
        if self._overlapping_unresolved(states):
            self._solver_silent = True
            stamp_s = next(iter(states.values())).stamp_ns / NS_PER_S
            self.get_logger().warning(
                f'no solver answered within {self._impact_wait_s:g} s of the footprints '
                f'overlapping at stamp {stamp_s:.3f} s: playing on without waiting at later '
                f'overlaps (the vehicles move freely through each other)'
            )

    def _all_at_rest(self, stamp_ns: int) -> bool:
        if len(self._runouts) < len(self._state_pubs):
            return False
        return all(r.rest_ns + self._rest_hold_ns <= stamp_ns for r in self._runouts.values())


def build_parser() -> argparse.ArgumentParser:
    """Return the scenario player's command-line parser."""
    parser = argparse.ArgumentParser(prog=program('scenario'), description=__doc__.splitlines()[0])
    parser.add_argument(
        'scenario',
        nargs='?',
        type=pathlib.Path,
        default=None,
        help=f'scenario YAML (default: the shipped {DEFAULT_SCENARIO})',
    )
    parser.add_argument(
        '--rate',
        type=float,
        default=1.0,
        help='real-time factor; 0 = as fast as possible (default 1)',
    )
    parser.add_argument(
        '--impact-wait',
        type=float,
        default=2.0,
        help='wall seconds to wait for the solver when footprints overlap '
        '(default 2; once unanswered, later overlaps are not waited for)',
    )
    parser.add_argument(
        '--wait-for-solver',
        type=float,
        default=10.0,
        help='wall seconds to wait for subscribers before playing',
    )
    parser.add_argument(
        '--subscribers',
        type=int,
        default=1,
        help='subscribers (solver, recorder) each state topic needs before playing (default 1)',
    )
    return parser


def main(args: list[str] | None = None) -> int:
    """Play a scenario file; exit 0 when every vehicle is at rest or the duration is over.

    ``args`` are the arguments after the program name (default: sys.argv[1:]).
    """
    argv = list(sys.argv if args is None else ['scenario', *args])
    return run_command('scenario', lambda: _play(argv))


def _checked_scenario(options: argparse.Namespace) -> Scenario:
    """Return the scenario to play; CommandError naming a bad option or file."""
    for name, value in (
        ('--rate', options.rate),
        ('--impact-wait', options.impact_wait),
        ('--wait-for-solver', options.wait_for_solver),
        ('--subscribers', options.subscribers),
    ):
        if not value >= 0:
            raise CommandError(f'{name} must be >= 0, got {value}')
    try:
        return load_scenario(options.scenario or default_scenario_path())
    except ValueError as error:
        raise CommandError(str(error)) from None


def _play(argv: list[str]) -> int:
    options = build_parser().parse_args(non_ros_arguments(argv)[1:])
    scenario = _checked_scenario(options)
    init_ros(argv)
    try:
        node = ScenarioPlayer(scenario, rate=options.rate, impact_wait_s=options.impact_wait)
    except (KeyboardInterrupt, Exception) as error:
        if rclpy.ok() and not isinstance(error, KeyboardInterrupt):
            raise
        # SIGINT or SIGTERM arrived while the node was being built: a clean shutdown.
        rclpy.try_shutdown()
        return 0
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        if not node.wait_for_solver(
            executor, options.wait_for_solver, subscribers=options.subscribers
        ):
            node.get_logger().warning('no subscriber on the state topics: playing anyway')
        steps = node.play(executor)
        node.get_logger().info(f'scenario {scenario.name!r} played: {steps} samples per vehicle')
        # Let latched post-impact messages and the last samples drain before leaving.
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
