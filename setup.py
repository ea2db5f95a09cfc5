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


data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/launch', glob('launch/*.py')),
    ('share/' + package_name + '/msg_docs', glob('msg_docs/*.md')),
] + tree('config', 'share/' + package_name + '/config')

# The ROS nodes: console scripts, and `ros2 run ccrl_ros <node>` looks in <prefix>/lib/ccrl_ros.
NODES = ('simulator', 'learner', 'advisor', 'teleop_advisor', 'supervisor', 'recorder')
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
    data_files=data_files,
    python_requires='>=3.10',
    install_requires=[
        'setuptools', 'numpy', 'scipy', 'statsmodels', 'matplotlib', 'PyYAML', 'numba',
        'rosbags', 'mcap>=1.6', 'tqdm', 'pyarrow', 'pandas', 'gymnasium',
    ],
    extras_require={
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
        'dask': ['distributed>=2024.1'],
        'test': ['pytest', 'hypothesis', 'flake8', 'distributed>=2024.1', 'mcap-ros2-support'],
    },
    zip_safe=False,
    maintainer='ccrl_ros developers',
    maintainer_email='dev@ccrl.invalid',
    description='Cognitive Collaborative Reinforcement Learning for ROS 2',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'ccrl = ccrl_ros.cli:main',
        ] + [f'{n} = ccrl_ros.nodes.{n}:main' for n in NODES],
    },
)
