"""The identifier's ROS-free core: the experiment it runs, and the fit and diagnose jobs on a recording."""
