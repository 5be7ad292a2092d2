# rosdep rules for the pip-only dependencies of xbridge_ros.
# Add to rosdep with:
#   echo "yaml file://$PWD/rosdep/xbridge_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-xbridge-ros.list
#   rosdep update
python3-mcap-pip:
  debian: {pip: {packages: [mcap]}}
  ubuntu: {pip: {packages: [mcap]}}
python3-mcap-ros2-support-pip:
  debian: {pip: {packages: [mcap-ros2-support]}}
  ubuntu: {pip: {packages: [mcap-ros2-support]}}
python3-zstandard-pip:
  debian: {pip: {packages: [zstandard]}}
  ubuntu: {pip: {packages: [zstandard]}}
python3-lz4-pip:
  debian: {pip: {packages: [lz4]}}
  ubuntu: {pip: {packages: [lz4]}}
python3-ruff-pip:
  debian: {pip: {packages: [ruff]}}
  ubuntu: {pip: {packages: [ruff]}}
# protocol_player's sqlite3 and message-compressed rosbag2 bags (and the tests)
python3-rosbags-pip:
  debian: {pip: {packages: [rosbags]}}
  ubuntu: {pip: {packages: [rosbags]}}
python3-mujoco-pip:
  debian: {pip: {packages: [mujoco]}}
  ubuntu: {pip: {packages: [mujoco]}}
python3-dask-distributed-pip:
  debian: {pip: {packages: ["dask[distributed]"]}}
  ubuntu: {pip: {packages: ["dask[distributed]"]}}
