"""The 1m2b and 4m two-link arms of Salvucci and Koseki as a ROS-free library (numpy only)."""
