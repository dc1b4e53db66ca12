"""Evaluation from recorded bags (issue 5), on the bag layer :mod:`fgs_nodes.bag`.

- :mod:`.bagmetrics`: the spec §8 metrics of a bag (``fgs_nodes.bag.read_bag`` arrays through
  ``core.metrics.compute_metrics``, the engine's table), the §9 flight-data analysis.
- :mod:`.figures`, :mod:`.report`: PNG figures, the Markdown report and the compare table.
- :mod:`.batch`: ``fgs batch``, many engine exposures recorded (``fgs_nodes.bag.write_result``) and analysed.

The commands are in :mod:`fgs_nodes.cli.evaluate`. Nothing here imports rclpy.
"""
