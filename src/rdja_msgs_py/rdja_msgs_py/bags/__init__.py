"""rosbag2 files: reading (``reading``), the recorded parameters (``parameters``), writing (``writing``)
and summaries (``summary``), with rosbags and the Jazzy typestore."""
