"""ROS type names to installed Python message classes, defined once (the recorder and the replay player).

Type names are rosbag2 / rosidl spellings, ``pkg/msg/Name`` (``pkg/Name`` is accepted).
Importing a message package loads no rclpy.
"""
from __future__ import annotations

import importlib


def message_class(msgtype: str):
    """The installed Python class of ``msgtype`` (e.g. ``fgs_msgs/msg/Centroid``), or None if absent."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        return None
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        return None
