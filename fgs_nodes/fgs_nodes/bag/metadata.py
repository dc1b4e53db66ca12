"""A rosbag2 folder's ``metadata.yaml``, parsed once: storage, counts and the FGS custom data.

A pure parser: it imports no other module of the bag layer (a bag without ``metadata.yaml``
is recovered by the reader, :func:`fgs_nodes.bag.read.read_metadata`).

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

    A folder with ``.mcap`` files but no ``metadata.yaml`` (a recording cut short) is a bag
    folder too: its messages are recovered (:mod:`fgs_nodes.bag.recover`).

    Raises
    ------
    BagError
        ``path`` does not exist, or is not a rosbag2 folder (no ``metadata.yaml`` and no ``.mcap``).
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f'{p}: no such bag')
    if p.is_file():
        if p.suffix in DATA_SUFFIXES and (p.parent / 'metadata.yaml').is_file():
            return p.parent
        raise BagError(f'{p}: not a rosbag2 bag folder (expected a folder with metadata.yaml'
                       + (', or name the folder of a cut-short .mcap' if p.suffix == '.mcap' else '') + ')')
    if not (p / 'metadata.yaml').is_file():
        if any(x.is_file() for x in p.glob('*.mcap')):
            return p
        if any(p.glob('*.db3')):
            raise BagError(f'{p}: not a rosbag2 bag folder (metadata.yaml missing; a sqlite3 bag cannot be '
                           'recovered without it)')
        raise BagError(f'{p}: not a rosbag2 bag folder (metadata.yaml missing, no .mcap file)')
    return p


def load_yaml(text: str):
    """A YAML document the bag's writers made (``metadata.yaml``, its custom data): ``yaml.safe_load``'s
    result, through libyaml's parser when PyYAML has it (ten times faster; same safe types)."""
    import yaml
    return yaml.load(text, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))


def _unreadable(folder: Path, exc: Exception) -> BagError:
    why = ' '.join(str(exc).split())      # one line (YAML errors span several)
    return BagError(f'{folder}: metadata.yaml unreadable ({type(exc).__name__}: {why})'
                    + ('; `fgs repair` rebuilds it from the MCAP data' if any(folder.glob('*.mcap')) else ''))


def metadata_info(folder) -> dict:
    """``rosbag2_bagfile_information`` of ``metadata.yaml`` of the rosbag2 folder ``folder``.

    Raises
    ------
    BagError
        ``metadata.yaml`` is missing or is not rosbag2 metadata.
    """
    folder = Path(folder)
    try:
        info = load_yaml((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        if not isinstance(info, dict):
            raise TypeError(f'rosbag2_bagfile_information is a {type(info).__name__}, not a mapping')
        return info
    except Exception as exc:  # noqa: BLE001 - YAML errors, a missing key, a wrong type
        raise _unreadable(folder, exc) from None


def parse_metadata(folder, info: dict | None = None) -> BagMetadata:
    """Parse ``metadata.yaml`` of the rosbag2 folder ``folder`` (only this file: a bag without one is read by
    :func:`fgs_nodes.bag.read.read_metadata`, which recovers it); ``info``: its
    :func:`metadata_info`, when the caller has read it already.

    Raises
    ------
    BagError
        ``metadata.yaml`` is missing or is not rosbag2 metadata.
    """
    folder = Path(folder)
    info = metadata_info(folder) if info is None else info
    try:
        return BagMetadata(folder, str(info.get('storage_identifier', '')), int(info.get('message_count') or 0),
                           {str(k): str(v) for k, v in (info.get('custom_data') or {}).items()})
    except Exception as exc:  # noqa: BLE001 - a wrong type
        raise _unreadable(folder, exc) from None


def parse_scenario(text: str):
    """A :class:`~fgs_nodes.core.scenario.Scenario` from a resolved scenario YAML document."""
    import yaml
    from ..core.scenario import from_document
    return from_document(yaml.safe_load(text))
