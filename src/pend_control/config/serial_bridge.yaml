# ros2 run pend_bridge serial_bridge --ros-args --params-file serial_bridge.yaml -p port:=/dev/ttyACM0
# The serial bridge's parameters with their defaults, for the real-plant graph (launch/real.launch.py;
# kept here, beside the graph, until pend_bridge ships its own).
/**:
  ros__parameters:
    port: ''                    # serial device of the Arduino Due (e.g. /dev/ttyACM0) or an emulator pty
    baud: 115200
    sensor_timeout: 0.1         # s without INFO: PWM 0 + STOP, trip
    command_timeout: 0.2        # s without pwm_cmd: PWM 0
    reconnect_period: 1.0       # s
    reply_timeout: 0.5          # s
    rail_length: 0.866          # m
    u_max: 100.0                # % PWM
    fan_pct: 0                  # % PWM
    auto_enable: false
