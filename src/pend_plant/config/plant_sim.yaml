# ros2 run pend_plant plant_sim --ros-args --params-file plant_sim.yaml
# The simulator's parameters with their defaults (SI units; see sim_node.py and the README).
/**:
  ros__parameters:
    model: utfpr2022            # shipped model name or a YAML path
    effects: ['']               # extra effects, "id" or "id:param=value,..."
    initial_state: [-1.0, 0.0, 0.0349, 0.0]   # x m (negative: mid-rail), xdot m/s, theta rad, thetadot rad/s
    noise_std: [0.0, 0.0]       # measurement noise std: cart m, pole rad
    seed: 0
    rate_hz: 100.0              # joint_states rate; each tick advances the plant 1/rate_hz s
    watchdog_timeout: 0.1       # s without pwm_cmd before the command is zeroed
    lockstep: false             # true: each step waits for the command answering the last state
    publish_clock: false        # true: the simulated time on /clock (for use_sim_time nodes)
    paused: false               # true: nothing steps or is published (arm and start at one simulated instant)
