# ros2 run pend_console console --ros-args --params-file console.yaml
# The operator console's parameters with their defaults; see docs/console.md.
/**:   # any node name: a renamed console (__node:=...) still matches
  ros__parameters:
    port: 8080                # TCP port of the page (0: any free port, logged)
    bind: 127.0.0.1           # loopback; another address only when asked (e.g. 0.0.0.0)
    rate_hz: 25.0             # updates sent to the pages per second (20 ... 60)
    window_s: 30.0            # s, span of the live plots
    plants: [plant_sim, serial_bridge]        # plant node names, the first running wins
    controllers: [cascade_pidf, lqr, smc]     # controller node names
    identifier: identifier    # identifier node name
    model: ''                 # model drawn over the plant at start ('' none; the page changes it)
    prediction_period: 3.0    # s between model overlay updates
    prediction_span: 6.0      # s of the latest samples the overlay predicts
