"""ROS 2 nodes and process shells: the only modules that import rclpy."""
