# ros2 run pend_control cascade_pidf --ros-args --params-file cascade_armax.yaml
# The thesis' ARMAX root-locus tuning (seed 000 Table 14), percent units; see docs/control.md.
/**:   # any node name: a renamed controller (__node:=...) still matches
  ros__parameters:
    model: utfpr2022
    preset: armax_rootlocus
    u_max: 70.0               # % PWM, the thesis firmware's clamp
    theta_ref_max: 0.1745     # rad (10 deg), limit of the outer loop's angle reference
    state_timeout: 0.1        # s without joint_states before control stops
