"""rosbag2 files: reading (``reading``), the recorded parameters (``parameters``, ``events``), writing
(``writing``), summaries (``summary``), MCAP records read strictly (``mcapfile``) and the salvage of a bag
whose writer never closed it (``reindex``), with rosbags, the mcap library and the Jazzy typestore."""
