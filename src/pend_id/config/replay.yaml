# ros2 run pend_id replay --ros-args --params-file replay.yaml -p bag:=bags/id_...
/**:
  ros__parameters:
    bag: ''
    topics: ['']                # empty: all
    rate: 1.0
    loop: false
    delay: 1.0                  # s
