# ROS parameters of the bench nodes, for `ros2 run drive_ros <node> --ros-args --params-file ...`
# or the launch file. Every node reads the same scenario; the recorder also writes the bag.
# The sections match whatever namespace the nodes run in (`/**`), so `-r __ns:=/drive0` keeps
# them. `ros2 param describe /<node> <name>` gives each parameter's meaning, unit and range.
/**:
  ros__parameters:
    use_sim_time: true
    scenario_file: ""        # a file or a scenario name (e.g. speed_step_pi); empty: demo
    seed: -1                 # -1: the scenario's seed
    references_from: ""      # a bag: its torque_ref/speed_ref become the reference profile
    ready_timeout: 60.0      # s (wall clock) to wait for the graph to connect
    command_timeout: 10.0    # s (wall clock) the plant waits for a period's command (watchdog)
/**/recorder:
  ros__parameters:
    bag_dir: "drive_ros_bag" # relative: below the namespace (drive0/drive_ros_bag)
    end_timeout: 10.0        # s (wall clock) without progress before the bag is closed anyway
