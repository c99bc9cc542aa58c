"""Serial bridge between ROS 2 and the Arduino Due firmware of the real plant."""
