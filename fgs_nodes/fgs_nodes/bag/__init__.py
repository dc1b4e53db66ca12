"""The bag layer, defined once: rosbag2 folders (MCAP written; MCAP or sqlite3 read) via ``rosbags``.

Below evaluation, replay and the nodes; imports nothing from ``rclpy``,
``fgs_msgs`` or :mod:`fgs_nodes.evaluate` (only ``fgs_nodes.core`` and
``fgs_nodes.topics``).

* :mod:`.typestore` — the one rosbags Typestore (Jazzy + fgs_msgs) and the raw-CDR stamp.
* :mod:`.metadata` — the one ``metadata.yaml`` parser (storage, custom data keys), ``BagError``.
* :mod:`.read` — the one storage reader (and the seam for recovering truncated MCAP,
  issue 10): the metadata (recovered without ``metadata.yaml``), raw and deserialised
  messages, counts, the recorded scenario, the validated whole bag for replay with
  ``select`` / ``parse_remaps``, ``decoder``.
* :mod:`.arrays` — :func:`read_bag`: the FGS topics as numpy arrays (``BagData``); :func:`read_rejections`.
* :mod:`.write` — :class:`BagWriter`, the one writer (recorder, HIL driver; ``flush_s`` bounds what
  a crash loses), and :func:`write_result` / :func:`record` for reference-engine runs.
* :mod:`.mcap` — the MCAP byte scanner: every complete record of a file, up to the first cut.
* :mod:`.recover` — a cut-short MCAP read sequentially (every complete message), and the warning.
* :mod:`.repair` — :func:`repair` (``fgs repair``): the recovered messages rewritten as a complete bag.
* :mod:`.files` — :func:`atomic_write_text`, the one way result files are written.
* :mod:`.logmap`, :mod:`.logtables`, :mod:`.logimport`, :mod:`.logexport` — ``fgs import`` / ``fgs export``:
  the column mapping file (its format), the CSV / Parquet logs it names read into the bag's units, those logs
  to a bag (built with :class:`~.write.FgsMessages`, as :func:`write_result`) and a scenario stub; back.
"""
from __future__ import annotations

from .arrays import BagData, read_bag, read_rejections
from .files import atomic_write_text
from .metadata import SCENARIO_KEY, SEED_KEY, TIME_MODE_KEY, BagError, BagMetadata, bag_folder, parse_scenario
from .recover import Recovery
from .repair import repair
from .read import (BagContents, TopicInfo, bag_scenario, custom_data, decoder, messages, open_bag, parse_remaps,
                   raw_messages, read_messages, read_metadata, select, topic_counts, topic_infos)
from .typestore import (MSG_NAMES, StepAckView, msg_dir, stamp_ns, step_ack_fields, step_ack_restamped, typestore,
                        with_definitions)
from .write import BagWriter, FgsMessages, record, write_result

__all__ = [
    'BagContents', 'BagData', 'BagError', 'BagMetadata', 'BagWriter', 'FgsMessages', 'MSG_NAMES', 'Recovery', 'SCENARIO_KEY',
    'SEED_KEY', 'TIME_MODE_KEY', 'TopicInfo', 'atomic_write_text', 'bag_folder', 'bag_scenario', 'custom_data',
    'decoder', 'messages', 'msg_dir', 'open_bag', 'parse_remaps', 'parse_scenario', 'raw_messages', 'read_bag',
    'read_messages', 'read_metadata', 'read_rejections', 'record', 'repair', 'select', 'stamp_ns', 'step_ack_fields',
    'step_ack_restamped', 'StepAckView', 'topic_counts', 'topic_infos', 'typestore', 'with_definitions', 'write_result',
]
