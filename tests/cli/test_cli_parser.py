"""``fgs``'s parser: each command's group is imported only for that command (``cli.GROUPS``), the table
names every command of every group, and ``fgs run`` starts without what evaluation, replay or the sweeps
import."""
import argparse
import importlib
import json
import subprocess
import sys

import pytest

from fgs_nodes import cli


@pytest.mark.parametrize('module, add, commands', cli.GROUPS)
def test_each_group_adds_exactly_the_commands_the_table_names(module, add, commands):
    sub = argparse.ArgumentParser().add_subparsers(dest='command')
    getattr(importlib.import_module(f'fgs_nodes.cli.{module}'), add)(sub)
    assert tuple(sub.choices) == commands


def test_a_command_builds_its_group_alone_and_no_command_builds_all():
    def commands(parser):
        return tuple(next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices)
    every = tuple(c for g in cli.GROUPS for c in g[2])
    assert commands(cli.build_parser()) == every
    assert commands(cli.build_parser('run')) == ('run',)
    assert commands(cli.build_parser('repair')) == ('evaluate', 'repair', 'compare', 'engine-record', 'batch')
    assert cli._command(['run', 'x.yaml']) == 'run' and cli._command(['--help']) is None
    assert cli._command(['nonsense']) is None and cli._command([]) is None


def test_fgs_run_imports_no_evaluation_replay_or_sweep():
    code = ('import json, sys; from fgs_nodes.cli import build_parser; build_parser("run"); '
            'print(json.dumps(sorted(m for m in sys.modules if m.startswith("fgs_nodes"))))')
    loaded = json.loads(subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                                       check=True).stdout)
    heavy = [m for m in loaded if m.startswith(('fgs_nodes.evaluate', 'fgs_nodes.replay', 'fgs_nodes.sweep',
                                                 'fgs_nodes.bag', 'fgs_nodes.study', 'fgs_nodes.cli.data'))]
    assert heavy == [], heavy
    assert 'fgs_nodes.cli.run' in loaded
