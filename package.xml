<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>xbridge_ros</name>
  <version>0.1.0</version>
  <description>A two-state cross-bridge (Huxley/MyoSim-type) half-sarcomere model published as a live ROS 2 muscle: activation and length commands in; force, bound fraction, length and slack out; MCAP recording and exact replay.</description>
  <maintainer email="xbridge-ros@users.noreply.github.com">xbridge_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- optional at run time (the numpy backend is used without it), but 100x faster -->
  <exec_depend>python3-numba</exec_depend>
  <!-- keys defined in rosdep/xbridge_ros.yaml (pip packages without a rosdistro key) -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <!-- chunk compression of the MCAP files, imported through mcap (zstd written, lz4 read) -->
  <exec_depend>python3-zstandard-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <!-- the hopper body (body_node, xbridge experiment hopping) -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-dask-distributed-pip</exec_depend>
  <!-- protocol_player: rosbag2 bags in sqlite3 or with message compression -->
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-ruff-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
