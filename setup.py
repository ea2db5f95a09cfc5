"""ccrl_ros: an ament_python package that also installs with pip."""
import os
import sys
from glob import glob

from setuptools import find_packages, setup

package_name = 'ccrl_ros'


def tree(src, dest):
    """data_files entries installing every file below ``src`` under ``dest``."""
    out = []
    for root, _dirs, files in os.walk(src):
        if files:
            rel = os.path.relpath(root, src)
            target = dest if rel == '.' else os.path.join(dest, rel)
            out.append((target, [os.path.join(root, f) for f in sorted(files)]))
    return out


# Every dependency, once: the pip requirement and the rosdep key package.xml declares for it
# (test/test_dependencies.py checks that the two files agree and that every import is
# declared). Keys are rosdistro's (rosdep/python.yaml) where one exists; the python3-*-pip
# keys rosdistro lacks are defined in rosdep.yaml, which rosdep reads once it is listed in a
# sources.list.d file (README: In a ROS 2 workspace).
RUNTIME = {
    'setuptools': 'python3-setuptools',  # the console scripts colcon writes import it
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'statsmodels': 'python3-statsmodels-pip',
    'matplotlib': 'python3-matplotlib',
    'PyYAML': 'python3-yaml',
    'numba': 'python3-numba',
    'pandas': 'python3-pandas',
    'pyarrow': 'python3-pyarrow-pip',
    'tqdm': 'python3-tqdm',
    'gymnasium': 'python3-gymnasium-pip',
    'rosbags': 'python3-rosbags-pip',
    'mcap>=1.6': 'python3-mcap-pip',   # bag/: Writer.flush(), StreamReader, CRCs
    # mcap and rosbags decompress chunks with these
    'lz4': 'python3-lz4-pip',
    'ruamel.yaml': 'python3-ruamel.yaml',
    'backports.zstd; python_version < "3.14"': 'python3-backports.zstd-pip',
    'nicegui>=3.19': 'python3-nicegui-pip',  # the advisor station's pages (nodes/station*)
    # ... served by uvicorn on a FastAPI app of the station's own (both NiceGUI's dependencies)
    'fastapi': 'python3-fastapi-pip',
    'uvicorn': 'python3-uvicorn-pip',
}
"""pip requirement -> rosdep key of every runtime dependency."""
ROS = {
    'ros-jazzy-rclpy[fastrtps]': ['rclpy', 'rcl_interfaces', 'builtin_interfaces',
                                  'rmw_fastrtps_cpp'],
    'ros-jazzy-common-interfaces': ['std_msgs', 'std_srvs', 'geometry_msgs',
                                    'visualization_msgs', 'diagnostic_msgs'],
}
"""The ``ros`` extra: the ROS 2 Jazzy wheels -> the ROS packages (exec_depend) they bring."""
ROS_ONLY = ['ament_index_python', 'launch', 'launch_ros']
"""ROS packages only the launch file needs; no wheel (a ROS 2 install has them)."""
TEST = {
    'pytest': 'python3-pytest',
    'pytest-xdist': 'python3-pytest-xdist-pip',  # make test: the tests without ROS, 2 workers
    'hypothesis': 'python3-hypothesis',
    # make test's linter and type checker, pinned so that CI's findings do not drift
    'ruff==0.17.7': 'python3-ruff-pip',
    'mypy==2.4.1': 'python3-mypy',
    'distributed>=2024.1': 'python3-distributed-pip',
    'mcap-ros2-support': 'python3-mcap-ros2-support-pip',  # a second CDR decoder, bag tests
    'selenium': 'python3-selenium-pip',  # the station's pages in a real headless Chromium
}
"""The ``test`` extra -> test_depend keys."""

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml', 'rosdep.yaml']),
    ('share/' + package_name + '/launch', glob('launch/*.py')),
    ('share/' + package_name + '/msg_docs', glob('msg_docs/*.md')),
] + tree('config', 'share/' + package_name + '/config')

# The ROS nodes: console scripts, and `ros2 run ccrl_ros <node>` looks in <prefix>/lib/ccrl_ros.
NODES = ('simulator', 'learner', 'advisor', 'teleop_advisor', 'station', 'supervisor',
         'recorder')
# colcon (setup.py install/develop) honours setup.cfg and puts the console scripts themselves
# in lib/ccrl_ros; pip (a wheel, also for -e) ignores that and puts them in <prefix>/bin, so
# only then add small sh wrappers in lib/ccrl_ros that exec them (a data_files script keeps its
# shebang, which would pick a python without rclpy). Adding them under colcon would collide
# with the console scripts of the same names. `pip install -e` installs no data_files at all.
if any(cmd in sys.argv for cmd in ('bdist_wheel', 'editable_wheel')):
    data_files.append(('lib/' + package_name, ['scripts/' + n for n in NODES]))

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    # the fast engine's C kernel, compiled at first use (ccrl_ros/engine/native.py)
    package_data={'ccrl_ros.engine': ['lean.c']},
    data_files=data_files,
    python_requires='>=3.10',
    install_requires=list(RUNTIME),
    extras_require={
        'ros': list(ROS),
        'dask': ['distributed>=2024.1'],
        'test': list(TEST),
    },
    zip_safe=False,
    maintainer='ccrl_ros developers',
    maintainer_email='dev@ccrl.invalid',
    description='Cognitive Collaborative Reinforcement Learning for ROS 2',
    license='Apache-2.0',
    entry_points={
        # The node executables go through ros_entry: without rclpy (no `ros` extra) they
        # say so in one line instead of an ImportError traceback.
        'console_scripts': [
            'ccrl = ccrl_ros.cli:main',
        ] + [f'{n} = ccrl_ros.ros_entry:{n}' for n in NODES],
    },
)
