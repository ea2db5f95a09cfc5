<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ccrl_ros</name>
  <version>0.1.0</version>
  <description>Cognitive Collaborative Reinforcement Learning (Gil, Stern and Edan): a learner that
    decides whether and when to ask an advisor for help and whether the advice is worth taking,
    as a fast experiment engine and as a distributed ROS 2 system.</description>
  <maintainer email="dev@ccrl.invalid">ccrl_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- setup.py holds the one list (RUNTIME, ROS, ROS_ONLY, TEST: pip name -> key);
       test/test_dependencies.py checks that this file agrees. python3-*-pip keys that
       rosdistro lacks are defined in rosdep.yaml (see the README). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-setuptools</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-statsmodels-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <exec_depend>python3-nicegui-pip</exec_depend>
  <exec_depend>python3-fastapi-pip</exec_depend>
  <exec_depend>python3-uvicorn-pip</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-backports.zstd-pip</exec_depend>  <!-- Python < 3.14; Jazzy has 3.12 -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist-pip</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-ruff-pip</test_depend>
  <test_depend>python3-mypy</test_depend>
  <test_depend>python3-distributed-pip</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <test_depend>python3-selenium-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
