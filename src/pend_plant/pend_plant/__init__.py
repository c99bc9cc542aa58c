"""Cart-and-pole physics: nonlinear model, composable physical effects, simulator node."""
