"""hrsg_recorder: the ROS side of :mod:`hrsg_bags` (which imports no rclpy).

:mod:`~hrsg_recorder.recorder`: the recorder node, ``python -m hrsg_recorder.recorder``;
:mod:`~hrsg_recorder.offline`: :func:`~hrsg_recorder.offline.write_bag`, a bag from rclpy
messages without a graph.
"""
