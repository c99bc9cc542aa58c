# ros2 run pend_id identifier --ros-args --params-file identifier.yaml
# The identifier's parameters with their defaults (see nodes/identifier_node.py, docs/experiments.md).
/**:
  ros__parameters:
    mode: open_loop             # open_loop | on_controller (controller remapped pwm_cmd:=pwm_ctrl, pwm_cmd_stamped:=pwm_ctrl_stamped)
    excitation: conditioned     # conditioned | prmls
    levels: 8
    min_hold: 0.1               # s
    amplitude: 50.0             # % PWM
    duration: 4.0               # s
    sample_time: 0.01           # s
    seed: 0
    deadband: 0.0               # rad
    pwm_limit: 70.0             # % PWM (above 70 %, the thesis firmware's limit, warns)
    limits.cart_min: 0.0433     # m
    limits.cart_max: 0.8227     # m
    limits.theta_max: 0.6283    # rad (36 deg)
    sensor_timeout: 0.2         # s
    command_timeout: 0.2        # s
    setpoint.levels: [0.433]    # m: cart set-points stepped through during an experiment
    setpoint.period: 0.0        # s each is held; 0: the identifier publishes no set-point
    tail: 0.2                   # s
    bag_folder: bags
    storage: mcap               # mcap | sqlite3
    chunk_duration: 0.5         # s
    fit.orders_theta_u: [3, 3, 2, 1]
    fit.orders_x_theta: [3, 3, 2, 0]
    fit.angle_limit_pct: 18.64
    diagnose.model: utfpr2022
    diagnose.max_steps: 4
    diagnose.include: ['']      # effect ids the ladder may add; empty: the whole catalog
