"""Small ROS helpers shared by the identification nodes (``identifier``, ``recorder``, ``replay``)."""
