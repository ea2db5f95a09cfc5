"""ROS 2 launch file of the ccrl_ros system, for a real ROS 2 install (colcon workspace).

    ros2 launch ccrl_ros ccrl.launch.py
    ros2 launch ccrl_ros ccrl.launch.py advisor:=teleop bag_path:=/tmp/ccrl_bag
    ros2 launch ccrl_ros ccrl.launch.py params_file:=/path/to/my_nodes.yaml record:=false
    ros2 launch ccrl_ros ccrl.launch.py params_file:=two.yaml advisors:=2

Starts simulator, supervisor, advisor (or teleop_advisor) and recorder, then the learner, all
in namespace ``ns`` with one parameter file (default: the installed config/ccrl_nodes.yaml).
The learner waits on its own until its peers are matched; unlike ``ccrl launch`` it does not
wait for the recorder (start the recorder a moment earlier with ``learner_delay``, default
3 s). When the learner finishes the session, the whole launch shuts down. Unlike ``ccrl
launch``, a launch runs exactly one session: set ``seed`` for another one.

Several advisors: with ``advisors:=N`` (N > 1; the parameter file must say ``n_advisors: N``
and give the sections ``advisor_1`` ..) the launch starts N advisor nodes ``advisor_0`` ..
``advisor_<N-1>``, node i with ``index: i``, each serving ``advisor_<i>/request_advice``.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler, TimerAction)
from launch.conditions import IfCondition, LaunchConfigurationEquals
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory('ccrl_ros')
    params = LaunchConfiguration('params_file')
    ns = LaunchConfiguration('ns')
    seed = LaunchConfiguration('seed')
    common = [params, {'seed': PythonExpression(['int(', seed, ')'])}]

    def node(executable, condition=None, extra=None):
        return Node(package='ccrl_ros', executable=executable, name=executable, namespace=ns,
                    parameters=common + (extra or []), output='screen', emulate_tty=True,
                    condition=condition)

    learner = node('learner')

    def advisors(context):
        """One simulated advisor node, or advisor_0 .. advisor_<N-1> for advisors:=N."""
        if LaunchConfiguration('advisor').perform(context) != 'simulated':
            return []
        count = int(LaunchConfiguration('advisors').perform(context))
        if count <= 1:
            return [node('advisor')]
        return [Node(package='ccrl_ros', executable='advisor', name=f'advisor_{i}',
                     namespace=ns, parameters=common + [{'index': i}], output='screen',
                     emulate_tty=True) for i in range(count)]

    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'ccrl_nodes.yaml'),
                              description='node parameter file (SessionConfig fields)'),
        DeclareLaunchArgument('ns', default_value='ccrl', description='namespace'),
        DeclareLaunchArgument('seed', default_value='0', description='session seed'),
        DeclareLaunchArgument('advisor', default_value='simulated',
                              description='simulated or teleop'),
        DeclareLaunchArgument('advisors', default_value='1',
                              description='simulated advisor nodes (the n_advisors of the '
                              'parameter file)'),
        DeclareLaunchArgument('record', default_value='true', description='start the recorder'),
        DeclareLaunchArgument('bag_path', default_value='ccrl_bag',
                              description='rosbag2 folder the recorder creates'),
        DeclareLaunchArgument('learner_delay', default_value='3.0',
                              description='seconds before the learner starts'),
        node('simulator'),
        node('supervisor'),
        OpaqueFunction(function=advisors),
        node('teleop_advisor', condition=LaunchConfigurationEquals('advisor', 'teleop')),
        node('recorder', condition=IfCondition(LaunchConfiguration('record')),
             extra=[{'bag_path': LaunchConfiguration('bag_path')}]),
        TimerAction(period=LaunchConfiguration('learner_delay'), actions=[learner]),
        RegisterEventHandler(OnProcessExit(
            target_action=learner,
            on_exit=[EmitEvent(event=Shutdown(reason='session finished'))])),
    ])
