# rosdep keys ccrl_ros needs that rosdistro's rosdep/python.yaml lacks (checked against
# ros/rosdistro at 8468e88ccd, 2026-08-22). Named python3-<pip name>-pip as rosdistro's
# REVIEW_GUIDELINES.md asks for pip-only keys; each installs exactly its pip package.
# rosdep reads this file once a sources.list.d entry names it:
#   echo "yaml file://$(ros2 pkg prefix ccrl_ros)/share/ccrl_ros/rosdep.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-ccrl_ros.list && rosdep update
python3-backports.zstd-pip:
  debian:
    pip:
      packages: [backports.zstd]
  fedora:
    pip:
      packages: [backports.zstd]
  osx:
    pip:
      packages: [backports.zstd]
  ubuntu:
    pip:
      packages: [backports.zstd]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  fedora:
    pip:
      packages: [distributed]
  osx:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-fastapi-pip:
  debian:
    pip:
      packages: [fastapi]
  fedora:
    pip:
      packages: [fastapi]
  osx:
    pip:
      packages: [fastapi]
  ubuntu:
    pip:
      packages: [fastapi]
python3-lz4-pip:
  debian:
    pip:
      packages: [lz4]
  fedora:
    pip:
      packages: [lz4]
  osx:
    pip:
      packages: [lz4]
  ubuntu:
    pip:
      packages: [lz4]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  osx:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  fedora:
    pip:
      packages: [mcap-ros2-support]
  osx:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-nicegui-pip:
  debian:
    pip:
      packages: [nicegui]
  fedora:
    pip:
      packages: [nicegui]
  osx:
    pip:
      packages: [nicegui]
  ubuntu:
    pip:
      packages: [nicegui]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  fedora:
    pip:
      packages: [pyarrow]
  osx:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
python3-pytest-xdist-pip:
  debian:
    pip:
      packages: [pytest-xdist]
  fedora:
    pip:
      packages: [pytest-xdist]
  osx:
    pip:
      packages: [pytest-xdist]
  ubuntu:
    pip:
      packages: [pytest-xdist]
python3-ruff-pip:
  debian:
    pip:
      packages: [ruff]
  fedora:
    pip:
      packages: [ruff]
  osx:
    pip:
      packages: [ruff]
  ubuntu:
    pip:
      packages: [ruff]
python3-selenium-pip:
  debian:
    pip:
      packages: [selenium]
  fedora:
    pip:
      packages: [selenium]
  osx:
    pip:
      packages: [selenium]
  ubuntu:
    pip:
      packages: [selenium]
python3-statsmodels-pip:
  debian:
    pip:
      packages: [statsmodels]
  fedora:
    pip:
      packages: [statsmodels]
  osx:
    pip:
      packages: [statsmodels]
  ubuntu:
    pip:
      packages: [statsmodels]
python3-uvicorn-pip:
  debian:
    pip:
      packages: [uvicorn]
  fedora:
    pip:
      packages: [uvicorn]
  osx:
    pip:
      packages: [uvicorn]
  ubuntu:
    pip:
      packages: [uvicorn]
