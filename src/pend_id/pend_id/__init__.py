"""Identification of the cart-pole: excitation, rosbag2 recording, ARX/ARMAX, model-against-measurement diagnosis."""
