"""Recording and reading rosbag2 (MCAP) bags; nothing in this package imports rclpy.

The rest of this documentation: ``docs/modules.md``, "ccrl_ros.bag".
"""
