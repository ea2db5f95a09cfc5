"""The wire protocol of the node system: every name, layout and encoding (no rclpy here).

Every topic and service of a session is named here with its standard message type, and every
channel's payload is written and read here: by the nodes that send and receive it, by
``ccrl launch`` and the launch file, and by the bag analysis that reads the recorded messages
back, so the two sides can never disagree. Numbers travel as text in
``diagnostic_msgs/KeyValue`` (``values.kv_text``); ``action`` and ``observation`` are arrays
whose positions only ``lockstep`` knows. ``msg_docs/`` documents each channel field by field
(``msg_docs/README.md`` lists them and their QoS); docs/reliability.md says what a node does
with a malformed message. The mode numbers are the supervisor's (``core/selftests.py``), the
cell numbering the world's (``GridWorld.index``): the wire carries cells, never states.

One module per group of channels -- ``names``, ``values``, ``lockstep``, ``episodes``,
``advice``, ``session`` -- and every name of them here: ``protocol.ACTION``.
"""
from ccrl_ros.protocol.advice import *  # noqa: F403
from ccrl_ros.protocol.episodes import *  # noqa: F403
from ccrl_ros.protocol.lockstep import *  # noqa: F403
from ccrl_ros.protocol.names import *  # noqa: F403
from ccrl_ros.protocol.session import *  # noqa: F403
from ccrl_ros.protocol.values import *  # noqa: F403
