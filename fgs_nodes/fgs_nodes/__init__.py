"""Fine-guidance system emulator for balloon-borne telescopes.

Layers, top to bottom (each imports only from below it; ``.importlinter``
holds the contracts and ``tests/test_import_layers.py`` shows they bite):

  cli        -- the ``fgs`` command (nothing imports it)
  nodes      -- the ROS 2 node executables (one Node subclass per file)
  replay     -- bag replay and hardware-in-the-loop runs (rclpy)
  graph      -- starting, supervising and stopping the node graph (no rclpy)
  evaluate   -- metrics, figures and reports from bags (no rclpy)
  study      -- the roll-leakage study with any runner (no rclpy)
  bag        -- the one bag layer: read, write, metadata (rosbags; no rclpy)
  qos, msgtypes -- QoS profiles and message classes (the ROS side of topics)
  topics     -- topic names, types and lockstep constants (no ROS)
  core       -- pure physics, estimation, control, the schema, the reference engine (no ROS)
"""
__version__ = '0.1.0'
