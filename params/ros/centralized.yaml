# ROS 2 parameters (the ros__parameters layout) with the values launch_scripts/centralized.yaml,
# decentralized.yaml, demo.yaml, injection.yaml and tank_chain.yaml set: either way gives the same
# run. Nodes, parameters and ranges: docs/nodes.md, "Parameters".
#   wncs launch launch_scripts/centralized.yaml --ros-args --params-file params/ros/centralized.yaml
#   ... --ros-args --params-file params/ros/centralized.yaml -p supervisor:sensor_threshold:=0.01
/supervisor:
  ros__parameters:
    sensor_threshold: 0.02      # m
    actuator_threshold: 1.0e-5  # m^3/s
    persistence_s: 2.0          # s of plant time
/**:
  ros__parameters:
    use_sim_time: false         # read-only: the suite's time is its slots
