"""Driver-side safety: the timing watchdog, URDF limits, stop reactions (ROS-free)."""
