"""ROS 2 launch file of the ccrl_ros system, for a real ROS 2 install (colcon workspace).

    ros2 launch ccrl_ros ccrl.launch.py
    ros2 launch ccrl_ros ccrl.launch.py advisor:=teleop bag_path:=/tmp/ccrl_bag
    ros2 launch ccrl_ros ccrl.launch.py advisor:=station   (a web page per advisor)
    ros2 launch ccrl_ros ccrl.launch.py params_file:=/path/to/my_nodes.yaml record:=false
    ros2 launch ccrl_ros ccrl.launch.py advisors:=2 seed:=3
    ros2 launch ccrl_ros ccrl.launch.py --show-args

Starts simulator, supervisor, advisor (or teleop_advisor, or station), recorder and learner,
all in namespace ``ns`` with one parameter file (default: the installed
config/ccrl_nodes.yaml) and the launch's own parameters after it (``seed``, ``n_advisors``,
``index``, ``bag_path``, the learner's ``launched_by``: while it waits it names what it waits
for without advising to start nodes by hand, and, when recording, the learner's ``readers: 2``
and the simulator's ``observation_readers: 2``: the first step waits until the recorder is
matched, so the bag is complete from the start). A launch runs exactly one session.

Before any node starts, the session is checked as the nodes will read it (ccrl_ros.
launch_plan): a bad argument or parameter, a ``bag_path`` that exists, ``advisors:=N`` with
a method that takes one advisor: the launch refuses in one line and exits 1.

Every node is required. When the learner finishes (exit 0) the launch shuts down and exits 0;
when any node dies (non-zero exit, a signal, a refused parameter), or another node exits 0
and the learner has not finished ``end_grace`` seconds later, the launch stops every node and
exits 1 with the reason in one line (``ros2 launch`` exits non-zero only for an exception in
an event handler; see ccrl_ros/launch_plan.py). A recorder that dies ends the session: a
session asked to record never runs unrecorded (``record:=false`` runs without a bag); if it
left its bag without ``metadata.yaml``, the line names the bag and ``ccrl bag-repair``. A node
that exits 0 before the learner is not reported unless the learner is still running
``end_grace`` later (on Ctrl-C every node does, and a launch started in the background does
not even see the SIGINT).

Several advisors: ``advisors:=N`` (default: the file's ``n_advisors``) starts ``advisor_0`` ..
``advisor_<N-1>``, node i with ``index: i``, serving ``advisor_<i>/request_advice``; every node
is given ``n_advisors: N``; a section ``advisor_<i>`` missing from the file is the default
advisor.
"""
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler, TimerAction)
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    import os

    from ccrl_ros.launch_plan import ARGUMENTS
    share = get_package_share_directory('ccrl_ros')
    defaults = {'params_file': os.path.join(share, 'config', 'ccrl_nodes.yaml')}
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=defaults.get(name, default),
                               description=text) for name, default, text in ARGUMENTS]
        + [OpaqueFunction(function=launch_session, args=[defaults['params_file']])])


def launch_session(context, default_params):
    """The nodes of the session and what their exits mean (ccrl_ros.launch_plan)."""
    from ccrl_ros.errors import CcrlError
    from ccrl_ros.launch_plan import ARGUMENTS, ExitWatch, plan_launch, refusal
    args = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    try:
        plan = plan_launch(args, default_params)
    except CcrlError as err:
        # An exception is what makes ros2 launch exit 1; it logs this one line.
        raise RuntimeError(refusal(err)) from None
    watch = ExitWatch('learner', plan.end_grace, plan.bag_path)
    actions = [LogInfo(msg=f'ccrl.launch.py: {note}') for note in plan.notes]
    if plan.bag_path:
        actions.append(LogInfo(msg=f'ccrl.launch.py: recording into {plan.bag_path}'))

    def on_shutdown(event, _context):
        watch.shutdown(getattr(event, 'reason', ''), getattr(event, 'due_to_sigint', False))

    def on_exit(name):
        def handler(event, _context):
            verdict, message = watch.exited(name, event.returncode)
            if verdict == 'finish':
                return [EmitEvent(event=Shutdown(reason=message))]
            if verdict == 'fail':
                raise RuntimeError(message)
            if verdict == 'wait':
                def check(_ctx):
                    failure = watch.grace_over(name)
                    if failure:
                        raise RuntimeError(failure)
                return [TimerAction(period=plan.end_grace,
                                    actions=[OpaqueFunction(function=check)])]
            if verdict == 'log':
                return [LogInfo(msg=message)]
            return None
        return handler

    actions.append(RegisterEventHandler(OnShutdown(on_shutdown=on_shutdown)))
    for spec in plan.nodes:
        node = Node(package='ccrl_ros', executable=spec.executable, name=spec.name,
                    namespace=plan.namespace, output='screen', emulate_tty=True,
                    parameters=[plan.params_file] + ([spec.parameters] if spec.parameters
                                                     else []),
                    additional_env=plan.env or None)
        actions.append(RegisterEventHandler(OnProcessExit(target_action=node,
                                                          on_exit=on_exit(spec.name))))
        if spec.name == 'learner' and plan.learner_delay > 0:
            actions.append(TimerAction(period=plan.learner_delay, actions=[node]))
        else:
            actions.append(node)
    return actions
