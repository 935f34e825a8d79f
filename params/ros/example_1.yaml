# ROS 2 parameters (the ros__parameters layout) with the values launch_scripts/example_1.yaml sets.
#   wncs launch launch_scripts/example_1.yaml --ros-args --params-file params/ros/example_1.yaml
/supervisor:
  ros__parameters:
    sensor_threshold: 0.05      # the channels' own units
    actuator_threshold: 0.1
    persistence_s: 2.0          # s of plant time
