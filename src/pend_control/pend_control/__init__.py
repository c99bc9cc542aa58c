"""Cascade PI-DF, LQR and sliding-mode controllers for the cart-pole, as tunable ROS 2 nodes."""
