# ros2 run pend_control arm_state_feedback --ros-args --params-file arm_state_feedback.yaml
# The helicopter arm's state feedback with integral action and observer (seed 002's design), with
# the node's defaults; see docs/helicopter.md.
/**:   # any node name: a renamed controller (__node:=...) still matches
  ros__parameters:
    model: cefetmg2024
    overshoot: 0.02           # fraction, of the dominant closed-loop poles
    settling_time: 2.0        # s, 2 % settling time of the dominant poles
    fast_pole_1: -20.0        # rad/s, third closed-loop pole
    fast_pole_2: -21.0        # rad/s, fourth closed-loop pole (integrator)
    observer_pole_1: 0.2      # z-plane
    observer_pole_2: 0.21
    observer_pole_3: 0.22
    theta_op: 0.7853981633974483      # rad (45 deg), operating point of the design
    u_min: 0.0                # V
    u_max: 8.5                # V
    state_timeout: 0.35       # s
    theta_min: -0.17453292519943295   # rad
    theta_max: 1.4835298641951802     # rad
