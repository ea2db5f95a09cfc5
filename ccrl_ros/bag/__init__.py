"""Recording and reading rosbag2 (MCAP) bags, with no rclpy import anywhere in this package."""
