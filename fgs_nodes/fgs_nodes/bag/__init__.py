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

import importlib

_WHERE = {   # name -> the module of this package that defines it (imported on first use: PEP 562)
    'arrays': ('BagData', 'read_bag', 'read_rejections'),
    'files': ('atomic_write_text',),
    'metadata': ('SCENARIO_KEY', 'SEED_KEY', 'TIME_MODE_KEY', 'BagError', 'BagMetadata', 'bag_folder', 'parse_scenario'),
    'recover': ('Recovery',),
    'repair': ('repair',),
    'read': ('BagContents', 'DAMAGE_REASONS', 'TopicInfo', 'bag_scenario', 'checked', 'custom_data', 'damage_counts',
             'decoded', 'decoder', 'messages', 'open_bag',
             'parse_remaps', 'raw_messages', 'read_messages', 'read_metadata', 'select', 'topic_counts',
             'topic_infos'),
    'typestore': ('MSG_NAMES', 'StepAckView', 'msg_dir', 'stamp_ns', 'step_ack_fields', 'step_ack_restamped',
                  'typestore', 'with_definitions'),
    'write': ('BagWriter', 'FgsMessages', 'record', 'write_result'),
}
_MODULE_OF = {name: module for module, names in _WHERE.items() for name in names}

# A name that is also a module's name is bound now: the first import of the module ``bag.repair`` (or
# ``bag.typestore``) sets the package's attribute of that name to the module, so it cannot wait for first use.
from .repair import repair  # noqa: E402,F401  (light: no numpy, no rosbags)
from .typestore import typestore  # noqa: E402,F401

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    """The package's names come from their modules on first use, so that a process importing one module
    (the recorder: the writer; the launcher: a file helper) does not import every reader, numpy array
    builder and the reference engine with it."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF))
