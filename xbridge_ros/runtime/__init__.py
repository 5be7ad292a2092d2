"""The muscle loop and its timing (no rclpy): loop, scheduler, commands, ticker."""
