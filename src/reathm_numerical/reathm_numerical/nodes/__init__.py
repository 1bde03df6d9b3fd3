"""rclpy nodes of reathm_numerical: thin wrappers mapping messages onto the cores."""
