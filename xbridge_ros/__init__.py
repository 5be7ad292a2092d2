"""xbridge_ros: a two-state cross-bridge half-sarcomere model as a ROS 2 muscle.

The numerical core lives in :mod:`xbridge_ros.core` and imports no ROS code; the
ROS 2 nodes (:mod:`xbridge_ros.ros.muscle_node`, :mod:`xbridge_ros.ros.protocol_player`)
are thin shells around it.
"""

__version__ = "0.1.0"
