# ROS parameters of the bench nodes, for `ros2 run drive_ros <node> --ros-args --params-file ...`
# or the launch file. Every node reads the same scenario; the recorder also writes the bag.
/**:
  ros__parameters:
    use_sim_time: true
    scenario_file: ""        # empty: the package's config/scenarios/demo.yaml
    seed: -1                 # -1: the scenario's seed
    ready_timeout: 60.0      # s (wall clock) to wait for the graph to connect
    command_timeout: 10.0    # s (wall clock) the plant waits for a period's command (watchdog)
recorder:
  ros__parameters:
    bag_dir: "drive_ros_bag"
    end_timeout: 10.0
