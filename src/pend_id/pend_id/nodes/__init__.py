"""The pend_id ROS 2 nodes (``identifier``, ``recorder``, ``replay``) and the ROS helpers they share."""
