"""rclpy nodes of reathm_winch_driver: thin wrappers mapping messages onto the cores."""
