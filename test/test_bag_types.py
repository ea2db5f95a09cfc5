"""The shipped service-event definitions: official hashes, no ROS needed, rclpy round trip."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from ccrl_ros.bag import types
from ccrl_ros.errors import BagError

REPO = Path(__file__).resolve().parents[1]
SHARES = types.share_dirs()
HAVE_ROS_SHARE = types.official_rihs01('rcl_interfaces/srv/SetParameters_Event', SHARES)
SYSTEM_EVENTS = ('rcl_interfaces/srv/SetParameters_Event', 'diagnostic_msgs/srv/SelfTest_Event',
                 'std_srvs/srv/Trigger_Event')


def test_every_shipped_definition_rehashes_to_its_official_hash():
    assert len(types.shipped_defs()) >= 25
    assert types.verify_shipped() == []


@pytest.mark.parametrize('msgtype', SYSTEM_EVENTS)
def test_system_event_types_are_shipped_and_self_contained(msgtype):
    args = types.connection_args(msgtype, allow_idl=False)
    assert args['msgdef'].startswith(types.IDL_SEP + 'IDL: ')
    store = get_typestore(Stores.EMPTY)
    store.register(types.types_from_msgdef(msgtype, args['msgdef']))
    assert msgtype in store.types


@pytest.mark.skipif(not HAVE_ROS_SHARE, reason='no installed ROS interface files')
def test_shipped_hashes_equal_the_installed_type_descriptions():
    shipped = types.shipped_defs()
    installed = types.installed_event_types(SHARES)
    assert set(installed) <= set(shipped)
    for msgtype in installed:
        assert shipped[msgtype][0] == types.official_rihs01(msgtype, SHARES), msgtype


@pytest.mark.skipif(not HAVE_ROS_SHARE, reason='no installed ROS interface files')
@pytest.mark.parametrize('msgtype', SYSTEM_EVENTS)
def test_shipped_text_is_what_the_generator_makes(msgtype):
    blocks = types.idl_blocks(msgtype, SHARES)
    assert types.shipped_defs()[msgtype][1] == types.join_blocks(blocks)


def test_message_types_come_from_the_jazzy_store():
    args = types.connection_args('std_msgs/msg/Int32MultiArray', allow_idl=False)
    assert args['rihs01'] == types.jazzy_store().hash_rihs01('std_msgs/msg/Int32MultiArray')
    assert args['rihs01'] == types.rihs01_from_msgdef('std_msgs/msg/Int32MultiArray',
                                                      args['msgdef'])


def test_unknown_type_is_a_one_line_error():
    with pytest.raises(BagError, match='no message definition') as err:
        types.connection_args('nopkg/msg/Nothing')
    assert '\n' not in str(err.value)


def test_usable_without_ros_packages(tmp_path):
    # Block rclpy and every ROS Python package, and hide the installed .idl files.
    code = (
        'import sys\n'
        'class Block:\n'
        '    ROS = ("rclpy", "rosidl", "rcl_interfaces", "std_msgs", "service_msgs",\n'
        '           "builtin_interfaces", "ament_index_python", "rpyutils")\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        '        if name.split(".")[0].startswith(self.ROS):\n'
        '            raise ImportError("blocked: " + name)\n'
        'sys.meta_path.insert(0, Block())\n'
        'sys.modules["rclpy"] = None\n'
        'from ccrl_ros.bag import types\n'
        'types.share_dirs = lambda: []\n'
        'for t in ("rcl_interfaces/srv/SetParameters_Event", "std_srvs/srv/Trigger_Event"):\n'
        '    print(types.connection_args(t)["rihs01"])\n'
    )
    out = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    hashes = out.stdout.split()
    assert hashes[0] == types.shipped_defs()['rcl_interfaces/srv/SetParameters_Event'][0]


@pytest.mark.skipif(importlib.util.find_spec('rclpy') is None, reason='rclpy not installed')
def test_shipped_definition_serializes_what_rclpy_deserializes():
    # rosbags -> CDR -> rclpy. (The other direction, rclpy's wire format read by rosbags, is
    # tested with real service events in test_recorder.py; rclpy.serialize_message itself
    # returns a buffer with 8 bytes of slack that rosbags rightly refuses.)
    import numpy as np
    from rcl_interfaces.srv import SetParameters
    from rclpy.serialization import deserialize_message

    msgtype = 'rcl_interfaces/srv/SetParameters_Event'
    store = get_typestore(Stores.EMPTY)
    store.register(types.types_from_msgdef(msgtype, types.shipped_defs()[msgtype][1]))
    T = store.types
    value = T['rcl_interfaces/msg/ParameterValue'](
        type=2, bool_value=False, integer_value=3, double_value=1.5, string_value='s',
        byte_array_value=np.array([], np.uint8), bool_array_value=np.array([], bool),
        integer_array_value=np.array([5, 6], np.int64),
        double_array_value=np.array([], np.float64), string_array_value=['a'])
    info = T['service_msgs/msg/ServiceEventInfo'](
        event_type=1, stamp=T['builtin_interfaces/msg/Time'](sec=7, nanosec=8),
        client_gid=np.arange(16, dtype=np.uint8), sequence_number=42)
    event = T[msgtype](
        info=info,
        request=[T['rcl_interfaces/srv/SetParameters_Request'](
            parameters=[T['rcl_interfaces/msg/Parameter'](name='episode', value=value)])],
        response=[T['rcl_interfaces/srv/SetParameters_Response'](
            results=[T['rcl_interfaces/msg/SetParametersResult'](successful=True,
                                                                 reason='4')])])
    raw = bytes(store.serialize_cdr(event, msgtype))
    msg = deserialize_message(raw, SetParameters.Event)
    assert (msg.info.event_type, msg.info.sequence_number, msg.info.stamp.sec) == (1, 42, 7)
    assert list(msg.info.client_gid) == list(range(16))
    param = msg.request[0].parameters[0]
    assert (param.name, param.value.integer_value, param.value.double_value) == (
        'episode', 3, 1.5)
    assert list(param.value.integer_array_value) == [5, 6]
    assert list(param.value.string_array_value) == ['a']
    assert msg.response[0].results[0].reason == '4'
    assert store.deserialize_cdr(raw, msgtype).request[0].parameters[0].name == 'episode'
