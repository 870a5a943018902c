<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>drive_ros</name>
  <version>0.1.0</version>
  <description>Electrical drive test bench emulation as rclpy nodes in lockstep simulated time
    (plant, current sensor with A/D timing, controller, speed PI, recorder, player), recording
    rosbag2 MCAP bags. Plants: PMSM, saturating PMSM with a two-level inverter, induction
    machine, SynRM. Current control: PI, deadbeat family, flatness-based MPC, finite-control-set
    control, induction-machine field-oriented control with the efficiency optimizer; speed PI.
    Sweeps and Monte-Carlo studies on dask. Models and controllers after J.-F. Stumper's
    dissertation (TU Muenchen).</description>
  <maintainer email="drive_ros@example.org">drive_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 packages: the nodes, their messages, the launch file -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>service_msgs</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Python libraries by their rosdep keys (pinned versions: requirements.txt); the ones
       without a Debian package have pip keys -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <exec_depend>python3-daqp-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <test_depend>python3-psutil</test_depend>
  <test_depend>ros2cli</test_depend>
  <test_depend>ros2topic</test_depend>
  <test_depend>ros2param</test_depend>
  <test_depend>ros2node</test_depend>
  <test_depend>ros2launch</test_depend>
  <test_depend>ros2run</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
