"""A rosbag2 folder's ``metadata.yaml``, parsed once: storage, counts and the FGS custom data.

The recorder (and every :class:`~fgs_nodes.bag.write.BagWriter`) stores the
resolved scenario YAML, the seed and the time mode under the keys below.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

SCENARIO_KEY = 'fgs.scenario_yaml'
SEED_KEY = 'fgs.seed'
TIME_MODE_KEY = 'fgs.time_mode'
DATA_SUFFIXES = ('.mcap', '.db3')


class BagError(RuntimeError):
    """A bag (or an option naming its contents) is unusable; the message says what and where."""


@dataclass(frozen=True)
class BagMetadata:
    """What ``metadata.yaml`` says about a bag.

    Attributes
    ----------
    folder : Path
        The rosbag2 folder.
    storage : str
        ``storage_identifier``: ``'mcap'`` or ``'sqlite3'``.
    message_count : int
        Messages the metadata lists (0 when the field is absent).
    custom : dict[str, str]
        ``custom_data`` (empty for a foreign bag).
    """

    folder: Path
    storage: str
    message_count: int = 0
    custom: dict[str, str] = field(default_factory=dict)

    @property
    def scenario_yaml(self) -> str | None:
        """The resolved scenario YAML the recorder stored, or None."""
        return self.custom.get(SCENARIO_KEY) or None

    @property
    def seed(self) -> int | None:
        """The scenario seed the recorder stored, or None."""
        s = self.custom.get(SEED_KEY)
        return int(s) if s not in (None, '') else None

    @property
    def time_mode(self) -> str | None:
        """``'lockstep'`` / ``'realtime'`` as recorded, or None."""
        return self.custom.get(TIME_MODE_KEY) or None


def bag_folder(path) -> Path:
    """The rosbag2 folder of ``path`` (the folder itself, or the folder of its ``.mcap``/``.db3`` file).

    Raises
    ------
    BagError
        ``path`` does not exist, or is not a rosbag2 folder (no ``metadata.yaml``).
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f'{p}: no such bag')
    if p.is_file():
        if p.suffix in DATA_SUFFIXES and (p.parent / 'metadata.yaml').is_file():
            return p.parent
        raise BagError(f'{p}: not a rosbag2 bag folder (expected a folder with metadata.yaml)')
    if not (p / 'metadata.yaml').is_file():
        raise BagError(f'{p}: not a rosbag2 bag folder (metadata.yaml missing)')
    return p


def read_metadata(path) -> BagMetadata:
    """Parse the ``metadata.yaml`` of the bag at ``path`` (folder or data file).

    Raises
    ------
    BagError
        Not a bag (see :func:`bag_folder`), or ``metadata.yaml`` is not rosbag2 metadata.
    """
    import yaml
    folder = bag_folder(path)
    try:
        info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        return BagMetadata(folder, str(info.get('storage_identifier', '')), int(info.get('message_count') or 0),
                           {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()})
    except Exception as exc:  # noqa: BLE001 - YAML errors, a missing key, a wrong type
        raise BagError(f'{folder}: metadata.yaml unreadable ({type(exc).__name__}: {exc})') from None


def custom_data(path) -> dict[str, str]:
    """The bag's custom metadata ``{key: value}`` (scenario YAML, seed, time mode)."""
    return dict(read_metadata(path).custom)


def parse_scenario(text: str):
    """A :class:`~fgs_nodes.core.scenario.Scenario` from a resolved scenario YAML document."""
    import yaml
    from ..core.scenario import from_document
    return from_document(yaml.safe_load(text))
