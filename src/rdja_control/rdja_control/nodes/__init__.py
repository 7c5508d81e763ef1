"""rclpy nodes: thin adapters between messages and the model library."""
