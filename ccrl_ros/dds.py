"""The Fast DDS profile every ccrl_ros process uses, and its default discovery (no rclpy here).

``ccrl launch`` gives it to every node through ``FASTRTPS_DEFAULT_PROFILES_FILE``; a node
started any other way (``ros2 run``, ``ros2 launch``, by hand) sets that variable itself before
rclpy starts (``use_profile``, called by ``nodes.common.run_node``). A user's own profile
(the variable already set) always wins.

The profile sets only the participant lease and the writer heartbeat: no transport, locator,
initial peer or interface list. So it never narrows nor widens discovery: rmw_fastrtps loads
it as the default participant QoS and then applies ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and
``ROS_STATIC_PEERS`` on top (``rmw_fastrtps_shared_cpp/src/participant.cpp``, jazzy), so
``subnet`` and static peers work with it (test/test_ros_discovery.py, two network
namespaces). Discovery itself: loopback unless the user chose otherwise — a node whose
environment names no range (``ROS_AUTOMATIC_DISCOVERY_RANGE`` and the deprecated
``ROS_LOCALHOST_ONLY`` unset, where ROS 2 would use the whole subnet) gets ``LOCALHOST``
(``use_default_discovery``); a range that is set is the user's choice and is kept.
"""
from __future__ import annotations

import os
from typing import Mapping, MutableMapping

PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'

DEFAULT_LEASE = 3
"""Seconds of the participant lease of every node but the recorder."""
RECORDER_LEASE = 30
"""The recorder's lease: other participants keep its endpoints (and every sample it has not
acknowledged) this long through a stall, instead of dropping it and what it missed after
3 s. The recorder is never restarted mid-session, so its ghost costs nothing."""

DDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- ccrl_ros: this participant declares a {lease} s lease (Fast DDS default 20 s). A node's
     is 3 s, so the endpoints of a killed node vanish within 3 s: until then a reliable
     keep-all writer (the simulator's observations) keeps every sample for the dead reader
     and blocks once its history is full (with 20 s a resumed learner stalled the
     simulator). The recorder's is 30 s: a stalled recorder is waited for, not dropped. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ccrl_ros_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>{lease}</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <!-- Writers announce unacknowledged samples every 100 ms (default 3 s). A sample the
       recorder missed (a starved process: its shared-memory queue overflows) is resent only
       after such a heartbeat, and the reader holds back everything that writer sent after it;
       a writer that exits first takes all of that with it (Fast DDS drops a vanished writer's
       undelivered samples), silently. With 3 s a low-rate writer (episode_summary, service
       events) was neither repaired nor acknowledged within the nodes' exit wait. -->
  <data_writer profile_name="ccrl_ros_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def dds_profile(lease: int = DEFAULT_LEASE) -> str:
    """:data:`DDS_PROFILE` with a participant lease of ``lease`` seconds."""
    return DDS_PROFILE.replace('{lease}', str(int(lease)))


def dds_profile_path(lease: int = DEFAULT_LEASE) -> str:
    """A file holding :func:`dds_profile` (written once per content, atomically)."""
    import hashlib
    import tempfile
    text = dds_profile(lease)
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = os.path.join(tempfile.gettempdir(), f'ccrl_ros_fastdds_{digest}.xml')
    if not os.path.exists(path):
        tmp = f'{path}.{os.getpid()}'
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(text)
        os.replace(tmp, path)
    return path


def is_ours(path: str) -> bool:
    """Whether ``path`` is a profile file of :func:`dds_profile_path` (of any lease), as
    opposed to a user's own."""
    import tempfile
    return (os.path.dirname(path) == tempfile.gettempdir()
            and os.path.basename(path).startswith('ccrl_ros_fastdds_'))


def profile_for(env: Mapping[str, str], lease: int = DEFAULT_LEASE) -> str:
    """The profile a process with environment ``env`` should use: the user's own if the
    variable names one, else ours with ``lease`` (also replacing ours of another lease)."""
    current = env.get(PROFILE_VARIABLE, '')
    return current if current and not is_ours(current) else dds_profile_path(lease)


DISCOVERY_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DEFAULT_DISCOVERY = 'LOCALHOST'
DISCOVERY = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET'}
"""A system's ``discovery`` -> the ROS_AUTOMATIC_DISCOVERY_RANGE of its processes (rcl)."""


def use_default_discovery(env: MutableMapping[str, str] | None = None) -> str:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``env`` (default: this process)
    unless the user chose a range (that variable or ``ROS_LOCALHOST_ONLY`` is set); the range
    in effect ('' if only ROS_LOCALHOST_ONLY says)."""
    env = os.environ if env is None else env
    if not env.get(DISCOVERY_VARIABLE, '').strip() and not env.get('ROS_LOCALHOST_ONLY',
                                                                   '').strip():
        env[DISCOVERY_VARIABLE] = DEFAULT_DISCOVERY
    return env.get(DISCOVERY_VARIABLE, '')


def use_profile(lease: int = DEFAULT_LEASE) -> str:
    """Point this process's Fast DDS at :func:`dds_profile` unless the user set a profile,
    and give it loopback discovery unless the user chose a range
    (:func:`use_default_discovery`); the profile in effect. Call before the first DDS
    participant (rclpy.init) exists."""
    use_default_discovery()
    os.environ[PROFILE_VARIABLE] = profile_for(os.environ, lease)
    return os.environ[PROFILE_VARIABLE]
