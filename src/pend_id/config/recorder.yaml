# ros2 run pend_id recorder --ros-args --params-file recorder.yaml
/**:
  ros__parameters:
    topics: [joint_states, pwm_cmd, pwm_applied, pwm_applied_stamped, setpoint]
    bag: ''                     # empty: a new rec_<UTC time> folder in bag_folder
    bag_folder: bags
    storage: mcap               # mcap | sqlite3
    chunk_duration: 0.5         # s
