"""The Fast DDS profile every ccrl_ros process uses (no rclpy here).

``ccrl launch`` gives it to every node through ``FASTRTPS_DEFAULT_PROFILES_FILE``; a node
started any other way (``ros2 run``, ``ros2 launch``, by hand) sets that variable itself before
rclpy starts (:func:`use_profile`, called by ``nodes.common.run_node``). A user's own profile
(the variable already set) always wins.
"""
from __future__ import annotations

import os

PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'

DDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- ccrl_ros: Fast DDS participants declare a 3 s lease (default 20 s), so the endpoints of a
     killed node vanish within 3 s. Until then a reliable keep-all writer (the simulator's
     observations) keeps every sample for the dead reader and blocks once its history is
     full: with the default lease a resumed learner stalled the simulator. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ccrl_ros_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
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


def dds_profile_path() -> str:
    """A file holding :data:`DDS_PROFILE` (written once per content, atomically)."""
    import hashlib
    import tempfile
    digest = hashlib.sha1(DDS_PROFILE.encode()).hexdigest()[:12]
    path = os.path.join(tempfile.gettempdir(), f'ccrl_ros_fastdds_{digest}.xml')
    if not os.path.exists(path):
        tmp = f'{path}.{os.getpid()}'
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(DDS_PROFILE)
        os.replace(tmp, path)
    return path


def use_profile() -> str:
    """Point this process's Fast DDS at :data:`DDS_PROFILE` unless the user set a profile;
    the profile in effect. Call before the first DDS participant (rclpy.init) exists."""
    if not os.environ.get(PROFILE_VARIABLE):
        os.environ[PROFILE_VARIABLE] = dds_profile_path()
    return os.environ[PROFILE_VARIABLE]
