"""The fenced examples of README.md and docs/*.md run as written.

Every ```sh / ```bash / ```console and ```python block of the documentation is extracted and run, in
the order it appears, in one scratch folder per document: a later block may use what an earlier one
wrote (``fgs run ... --out runs/x`` then ``fgs evaluate runs/x/bag``). The scratch folder links the
repository's read-only folders (``scenarios/``, ``tests/``, ``tools/``, ...), so the commands read as
they do from the repository root and write only under the scratch folder. Shell blocks run with
``bash -eo pipefail``; in a ```console block only the ``$ `` lines are commands. Every block gets its
own leased ROS_DOMAIN_ID (the launcher's lease, as ``tests/conftest.py`` hands out).

A block that would take long (a 300 s study, a sweep, ``make test``) or needs what this machine has
not (Docker, ros2cli, ros2 launch) is skipped by the rule: an HTML comment ``<!-- not run: REASON -->``
on the line right before its opening fence. The skipped blocks are counted and each needs a reason.
"""
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO_ROOT, allocate_domain_id

REPO = Path(REPO_ROOT)
DOCS = [REPO / 'README.md'] + sorted((REPO / 'docs').glob('*.md'))
SHELL_LANGS = {'sh', 'bash', 'console'}
LANGS = SHELL_LANGS | {'python'}
NOT_RUN = re.compile(r'^<!--\s*not run:\s*(?P<reason>.*?)\s*-->\s*$')
FENCE = re.compile(r'^(?P<fence>```+)\s*(?P<lang>[\w+-]*)\s*$')
#: read-only parts of the repository a documented command may name (relative to the repository root)
LINKED = ('.venv', 'bin', 'benchmarks', 'examples', 'fgs_msgs', 'fgs_nodes', 'ros2_ws', 'scenarios', 'tests', 'tools',
          'Makefile', 'requirements.txt', 'constraints.txt')
#: at most this many blocks of all the documents are skipped
MAX_SKIPPED = 12
#: [s] one block's limit, a guard against a hang (the examples are chosen short: ``--duration-s`` of a few
#: seconds, under a minute a document on an idle 2-core machine; a shared one is several times slower)
BLOCK_TIMEOUT_S = 180


class Block:
    """One fenced block: its document, first line (1-based), language, text and skip reason (or None)."""

    def __init__(self, doc, line, lang, text, skip):
        self.doc, self.line, self.lang, self.text, self.skip = doc, line, lang, text, skip

    def where(self):
        return f'{self.doc.relative_to(REPO)}:{self.line}'

    def script(self):
        """The code to run: a shell script (``$ `` lines of a console block) or Python source."""
        if self.lang == 'console':
            return '\n'.join(line[2:] for line in self.text.splitlines() if line.startswith('$ '))
        return self.text


def blocks(doc):
    """The runnable fenced blocks of ``doc`` in order (other fences, e.g. diagrams, are passed over)."""
    out, lines = [], doc.read_text(encoding='utf-8').splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, fence, lang = i, m['fence'], m['lang'].lower()
        i += 1
        body = []
        while i < len(lines) and lines[i].strip() != fence:
            body.append(lines[i])
            i += 1
        assert i < len(lines), f'{doc.relative_to(REPO)}:{start + 1}: the fence is never closed'
        i += 1
        if lang in LANGS:
            prev = NOT_RUN.match(lines[start - 1].strip()) if start > 0 else None
            out.append(Block(doc, start + 1, lang, '\n'.join(body) + '\n', prev['reason'] if prev else None))
    return out


def all_blocks():
    return [b for doc in DOCS for b in blocks(doc)]


def _scratch(tmp_path):
    for name in LINKED:
        if (REPO / name).exists():
            (tmp_path / name).symlink_to(REPO / name)
    return tmp_path


def _run(block, cwd):
    lease = allocate_domain_id()
    try:
        from fgs_nodes.graph import ros_env
        env = ros_env(lease.domain_id)
        env['PATH'] = f'{REPO / "bin"}{os.pathsep}{env.get("PATH", "")}'
        env['MPLBACKEND'] = 'Agg'
        if block.lang == 'python':
            args = [sys.executable, '-c', block.script()]
        else:
            args = ['bash', '-eo', 'pipefail', '-c', block.script()]
        t0 = time.monotonic()
        try:
            r = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S,
                               start_new_session=True)
        except subprocess.TimeoutExpired as exc:
            pytest.fail(f'{block.where()}: still running after {BLOCK_TIMEOUT_S} s (mark it <!-- not run: ... -->'
                        f' or shorten it)\n{exc.stdout or ""}\n{exc.stderr or ""}')
        assert r.returncode == 0, (f'{block.where()} ({block.lang}) exited {r.returncode} after '
                                   f'{time.monotonic() - t0:.1f} s:\n{block.script()}\n--- stdout:\n'
                                   f'{r.stdout[-3000:]}\n--- stderr:\n{r.stderr[-3000:]}')
        print(f'{block.where()}: {time.monotonic() - t0:.1f} s', file=sys.__stderr__)   # with -s: where the time goes
    finally:
        lease.release()


@pytest.mark.timeout(600)
@pytest.mark.parametrize('doc', DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_the_examples_of_each_document_run(doc, tmp_path):
    todo = [b for b in blocks(doc) if b.skip is None]
    cwd = _scratch(tmp_path)
    for block in todo:
        _run(block, cwd)


def test_skipped_blocks_are_few_and_each_says_why():
    every = all_blocks()
    skipped = [b for b in every if b.skip is not None]
    assert all(b.skip for b in skipped), [b.where() for b in skipped if not b.skip]
    assert len(skipped) <= MAX_SKIPPED, (f'{len(skipped)} blocks are not run (at most {MAX_SKIPPED}): '
                                         + ', '.join(b.where() for b in skipped))
    assert len(every) - len(skipped) >= 2 * len(skipped), 'most documented examples must run'


def test_a_not_run_comment_must_sit_right_before_a_block():
    """A ``not run`` comment away from its block would leave the block to run and the comment meaning nothing."""
    stray = []
    for doc in DOCS:
        lines = doc.read_text(encoding='utf-8').splitlines()
        for i, line in enumerate(lines):
            if NOT_RUN.match(line.strip()):
                nxt = FENCE.match(lines[i + 1]) if i + 1 < len(lines) else None
                if not nxt or nxt['lang'].lower() not in LANGS:
                    stray.append(f'{doc.relative_to(REPO)}:{i + 1}')
    assert not stray, f'not-run comments not right before a runnable block: {stray}'


HISTORY = re.compile(r'\b(stop|issue) [0-9]+\b', re.IGNORECASE)
HEX_WORD = re.compile(r'\b[0-9a-fA-F]{7,40}\b')


def _history_lines(text):
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        hexes = [w for w in HEX_WORD.findall(line) if re.search('[0-9]', w) and re.search('[a-fA-F]', w)]
        if HISTORY.search(line) or hexes:
            out.append((n, line.strip()[:120]))
    return out


def test_the_docs_hold_no_history():
    """README and docs state facts in the present tense: no stop or issue numbers, no commit hashes."""
    found = [f'{doc.relative_to(REPO)}:{n}: {line}' for doc in DOCS
             for n, line in _history_lines(doc.read_text(encoding='utf-8'))]
    assert not found, 'history in the docs (it belongs in commit messages):\n' + '\n'.join(found)


def test_the_history_check_can_fail():
    assert _history_lines('fixed at stop 25\nsee issue 13\non ab8320a\n') == [
        (1, 'fixed at stop 25'), (2, 'see issue 13'), (3, 'on ab8320a')]
    assert _history_lines('0.0376 arcsec/um, 1e-9, fsc1, deadbeef, 1234567\n') == []


def test_the_block_rules_can_fail(tmp_path):
    doc = tmp_path / 'x.md'
    doc.write_text('```sh\ntrue\n```\n<!-- not run: slow -->\n```python\nx\n```\n```\ndiagram\n```\n'
                   '```console\n$ echo hi\nhi\n```\n')
    got = [(b.line, b.lang, b.skip, b.script()) for b in blocks(doc)]
    assert got == [(1, 'sh', None, 'true\n'), (5, 'python', 'slow', 'x\n'), (11, 'console', None, 'echo hi')]
