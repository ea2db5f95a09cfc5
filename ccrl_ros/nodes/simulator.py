"""The simulator node: the grid world's side of the lockstep, and its pictures.

It owns a :class:`~ccrl_ros.core.agent.GridSimulator` for the world file of parameter ``world``
under the rules ``env.*``. Every ``action`` [episode, step, move] gets exactly one
``observation`` back: move -1 resets the world for that episode (the reply is the start cell,
step 0); a move 0..5 is applied (the reply is the new cell, its reward, event, terminal and
done flags). An action that does not fit the world's state (another episode, a step already
taken, a move after the episode ended, a move outside 0..5) is refused with a log line and no
reply: the learner is the only one who may step the world, in order.

Published latched for viewers and bags: ``world`` (the world and rules as YAML) and
``world_markers`` (obstacles, start, goal, field of view in frame ``grid``, one cell = 1 m);
``robot_marker`` follows the robot at most every ``robot_marker_period`` seconds, so drawing
never slows the lockstep.
"""
from __future__ import annotations

import sys
import time

from builtin_interfaces.msg import Duration as DurationMsg
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Float64MultiArray, Int32MultiArray, MultiArrayDimension
from std_msgs.msg import MultiArrayLayout, String
from rclpy.timer import Timer
from visualization_msgs.msg import Marker, MarkerArray

from ccrl_ros import fields, protocol
from ccrl_ros.core.agent import GridSimulator
from ccrl_ros.core.world import GridWorld, load_world
from ccrl_ros.nodes import common

SECTIONS = ('world', 'env')
EXTRAS = {
    'robot_marker_period': (0.1, fields.number(
        'Seconds between robot_marker updates (0 = one per step, slows the lockstep).',
        0.0, 3600.0)),
    'observation_readers': (1, fields.number(
        'Readers the observation writer must have matched (writer side) before it answers '
        'the first action, at least: 1 = the learner; ccrl launch sets 2 when it records. '
        'The first observation also waits for every reader the graph knows of, and for the '
        'recorder when the learner expects one (its session_status says record). Waits at '
        'most readers_timeout.', 1, 64, integer=True)),
    'readers_timeout': (5.0, fields.number(
        'Seconds the first observation waits for its readers; then it is sent anyway, with '
        "a warning (keep it below the learner's step_timeout).", 0.0, 3600.0,
        dynamic=True)),
}
HOLD_PERIOD = 0.01
"""Seconds between two checks of a held first observation."""


def observation_layout() -> MultiArrayLayout:
    return MultiArrayLayout(dim=[MultiArrayDimension(
        label=','.join(protocol.OBSERVATION_FIELDS), size=len(protocol.OBSERVATION_FIELDS),
        stride=len(protocol.OBSERVATION_FIELDS))], data_offset=0)


def _color(r: float, g: float, b: float, a: float) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _cell_point(cell) -> Point:
    # Cell (x, y, z) is drawn as the unit cube centred on (x + 0.5, y + 0.5, z + 0.5).
    return Point(x=cell[0] + 0.5, y=cell[1] + 0.5, z=cell[2] + 0.5)


def world_markers(world: GridWorld, stamp) -> MarkerArray:
    """Obstacles, start, goal, field of view and the grid's bounding box."""
    def marker(mid: int, ns: str, mtype: int, color: ColorRGBA) -> Marker:
        m = Marker(type=mtype, action=Marker.ADD, id=mid, ns=ns, color=color,
                   lifetime=DurationMsg(sec=0, nanosec=0), frame_locked=False)
        m.header.frame_id = protocol.FRAME
        m.header.stamp = stamp
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 1.0
        return m

    obstacles = marker(0, 'obstacles', Marker.CUBE_LIST, _color(0.45, 0.45, 0.5, 0.85))
    obstacles.points = [_cell_point(c) for c in sorted(world.obstacles)]
    start = marker(1, 'start', Marker.CUBE, _color(0.1, 0.8, 0.2, 0.9))
    start.pose.position = _cell_point(world.start)
    goal = marker(2, 'goal', Marker.CUBE, _color(1.0, 0.75, 0.0, 0.95))
    goal.pose.position = _cell_point(world.goal)
    fov = marker(3, 'field_of_view', Marker.CUBE, _color(0.2, 0.5, 1.0, 0.15))
    lo, hi = world.fov_min, world.fov_max
    fov.pose.position = Point(x=(lo[0] + hi[0] + 1) / 2, y=(lo[1] + hi[1] + 1) / 2,
                              z=(lo[2] + hi[2] + 1) / 2)
    fov.scale.x, fov.scale.y, fov.scale.z = (float(h - low + 1) for low, h in zip(lo, hi))
    box = marker(4, 'bounds', Marker.LINE_LIST, _color(0.8, 0.8, 0.8, 0.6))
    box.scale.x = 0.03
    n = float(world.size)
    corners = [(x, y, z) for x in (0.0, n) for y in (0.0, n) for z in (0.0, n)]
    for i, a in enumerate(corners):
        for b in corners[i + 1:]:
            if sum(p != q for p, q in zip(a, b)) == 1:
                box.points += [Point(x=a[0], y=a[1], z=a[2]), Point(x=b[0], y=b[1], z=b[2])]
    return MarkerArray(markers=[obstacles, start, goal, fov, box])


class SimulatorNode(common.CcrlNode):
    def __init__(self) -> None:
        super().__init__('simulator')
        cfg = common.declare_session(self, SECTIONS)
        extras = common.declare_extras(self, EXTRAS)
        self.world = load_world(cfg.world)
        self.sim = GridSimulator(self.world.compile(cfg.env))
        self.size = self.world.size
        self.cells = [self.world.cell(s) for s in range(self.world.n_states)]
        self.episode_done = True
        self.steps = 0
        self.extras = extras
        self.readers = extras['observation_readers']
        self.readers_ok = False
        self.held_since = 0.0
        self.hold_timer: Timer | None = None

        self.obs_pub = self.create_publisher(Float64MultiArray, protocol.OBSERVATION,
                                             common.LOCKSTEP)
        self.world_pub = self.create_publisher(String, protocol.WORLD, common.LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, protocol.WORLD_MARKERS,
                                                 common.LATCHED)
        self.robot_pub = self.create_publisher(Marker, protocol.ROBOT_MARKER, common.MARKER)
        self.flush_publishers = [self.obs_pub, self.robot_pub]
        self.create_subscription(Int32MultiArray, protocol.ACTION, self.on_action,
                                 common.LOCKSTEP)
        self.obs = Float64MultiArray(layout=observation_layout(),
                                     data=[0.0] * len(protocol.OBSERVATION_FIELDS))
        self.session_record = False
        """Whether the learner of the session served expects a recorder (a second reader)."""
        self.watch_session()

        self.world_pub.publish(String(data=protocol.encode_world(self.world, cfg.env)))
        self.markers_pub.publish(world_markers(self.world, self.get_clock().now().to_msg()))

        self.robot = Marker(type=Marker.SPHERE, action=Marker.ADD, id=0, ns='robot',
                            color=_color(0.9, 0.1, 0.1, 1.0))
        self.robot.header.frame_id = protocol.FRAME
        self.robot.pose.orientation.w = 1.0
        self.robot.scale.x = self.robot.scale.y = self.robot.scale.z = 0.8
        self.robot_dirty = False
        period = extras['robot_marker_period']
        self.marker_every_step = period == 0.0
        if not self.marker_every_step:
            self.create_timer(period, self.publish_robot)
        self.get_logger().info(protocol.simulator_ready_line(self.world, cfg.env))

    def publish_robot(self) -> None:
        if not self.robot_dirty:
            return
        self.robot_dirty = False
        x, y, z = self.cells[self.sim.state]
        self.robot.pose.position = Point(x=x + 0.5, y=y + 0.5, z=z + 0.5)
        self.robot.header.stamp = self.get_clock().now().to_msg()
        self.robot_pub.publish(self.robot)

    def refuse(self, why: str) -> None:
        self.get_logger().error(f'action refused: {why}', throttle_duration_sec=1.0)

    def on_action(self, msg: Int32MultiArray) -> None:
        data = msg.data
        action = protocol.decode_action(data)
        if action is None:
            self.refuse(f'expected [episode, step, move], got {list(data)}')
            return
        episode, step, move = action
        if action.is_reset:
            if episode < 1 or step != 0:
                self.refuse(f'reset needs episode >= 1 and step 0, got {list(data)}')
                return
            state = self.sim.reset(episode)
            self.episode_done = False
            protocol.write_observation(self.obs.data, episode, 0, self.cells[state])
        else:
            if self.episode_done or episode != self.sim.episode:
                self.refuse(f'episode {episode} is not running (current {self.sim.episode}, '
                            f'{"ended" if self.episode_done else "running"})')
                return
            if step != self.sim.step_count:
                self.refuse(f'step {step} out of order, expected {self.sim.step_count}')
                return
            if not 0 <= move < protocol.N_MOVES:
                self.refuse(f'move {move} outside 0..{protocol.N_MOVES - 1}')
                return
            out = self.sim.step(move)
            self.steps += 1
            self.episode_done = out.done
            protocol.write_observation(self.obs.data, episode, out.step, self.cells[out.state],
                                       out.reward, out.event, out.terminal, out.done)
        if self.hold_timer is not None:
            return  # an observation is held already: it goes out with this one's values
        if action.is_reset and episode == 1:
            self.readers_ok = False  # a (new) session's first observation
        if not self.readers_ok:
            if not self.readers_matched():
                # The recorder's reader can be matched on its side before this writer matched
                # it (discovery is asymmetric): a volatile sample sent now would not reach it.
                self.held_since = time.monotonic()
                self.hold_timer = self.create_timer(HOLD_PERIOD, self.release_held)
                return
            self.readers_ok = True
        self.send_observation()

    def readers_wanted(self) -> int:
        return max(self.readers, 2 if self.session_record else 1)

    def readers_matched(self) -> bool:
        return common.every_reader_matched(self, self.obs_pub, self.readers_wanted())

    def session_begun(self, status) -> None:
        super().session_begun(status)
        self.session_record = status.record

    def release_held(self) -> None:
        """Send the held first observation once its readers are matched (or time is up)."""
        waited = time.monotonic() - self.held_since
        ready = self.readers_matched()
        if not ready and waited < self.extras['readers_timeout']:
            return
        if not ready:
            matched = self.obs_pub.get_subscription_count()
            known = len(self.get_subscriptions_info_by_topic(self.obs_pub.topic_name))
            self.get_logger().warning(f'observation has {matched} of '
                                      f'{max(self.readers_wanted(), known)} readers after '
                                      f'{waited:.1f} s: sending anyway')
        if self.hold_timer is not None:
            self.destroy_timer(self.hold_timer)
        self.hold_timer = None
        self.readers_ok = True
        self.send_observation()

    def send_observation(self) -> None:
        if not self.publish(self.obs_pub, self.obs):
            self.exit_code, self.finished = common.EXIT_FAILED, True
            return
        self.robot_dirty = True
        if self.marker_every_step:
            self.publish_robot()

    def on_exit(self) -> None:
        self.publish_robot()


def main(args: list[str] | None = None) -> None:
    sys.exit(common.run_node('simulator', SimulatorNode, args, help_text=lambda: common.usage(
        'simulator', __doc__, common.node_parameters(SECTIONS, EXTRAS))))


if __name__ == '__main__':
    main()
