# ros2 run pend_control arm_pid --ros-args --params-file arm_pid.yaml
# The helicopter arm's PID (seed 002's gains), with the node's defaults; see docs/helicopter.md.
/**:   # any node name: a renamed controller (__node:=...) still matches
  ros__parameters:
    model: cefetmg2024
    Kp: 1.15                  # V/rad
    Ki: 5.07                  # V/(rad s)
    Kd: 0.06                  # V s/rad
    u_min: 0.0                # V, lowest voltage sent
    u_max: 8.5                # V, highest voltage sent
    state_timeout: 0.35       # s without joint_states before control stops
    theta_min: -0.17453292519943295   # rad (-10 deg), lowest arm angle
    theta_max: 1.4835298641951802     # rad (85 deg), highest arm angle
