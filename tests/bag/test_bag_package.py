"""``fgs_nodes.bag``'s names load on first use (the recorder and the launcher import one module each), and
each is the function or class its module defines, whichever of the package's modules were imported first."""
import importlib
import json
import subprocess
import sys
import types

import pytest

import fgs_nodes.bag as B

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along


def test_every_name_is_its_module_s_object_after_every_module_is_imported():
    for module in B._WHERE:
        importlib.import_module(f'fgs_nodes.bag.{module}')
    for name in B.__all__:
        value = getattr(B, name)
        assert not isinstance(value, types.ModuleType), name
        assert value is getattr(importlib.import_module(f'fgs_nodes.bag.{B._MODULE_OF[name]}'), name)


def test_the_writer_alone_does_not_import_the_readers_or_the_engine():
    code = ('import json, sys; import fgs_nodes.bag as B; B.BagWriter; B.atomic_write_text; '
            'print(json.dumps(sorted(m for m in sys.modules if m.startswith(("fgs_nodes", "rosbags")))))')
    loaded = json.loads(subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                                       check=True).stdout)
    assert 'fgs_nodes.bag.write' in loaded
    assert not [m for m in loaded if m in ('fgs_nodes.bag.arrays', 'fgs_nodes.bag.read', 'fgs_nodes.core.engine')
                or m.startswith('rosbags.rosbag2')], loaded


def test_an_unknown_name_is_an_attribute_error():
    try:
        B.no_such_thing
    except AttributeError as exc:
        assert "no attribute 'no_such_thing'" in str(exc)
    else:
        raise AssertionError('no AttributeError')
