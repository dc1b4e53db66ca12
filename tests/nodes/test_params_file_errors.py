"""A node given a --params-file that is not a YAML parameter file (binary bytes) says so in one line
naming the file, exit code 2, no traceback."""
import subprocess

import numpy as np

from fgs_nodes.graph import executable


def test_a_binary_params_file_is_named_in_one_line(tmp_path, ros_env):
    f = tmp_path / 'params.yaml'
    f.write_bytes(np.random.default_rng(4).bytes(2048))
    r = subprocess.run([str(executable('estimator')), '--ros-args', '--params-file', str(f)], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith('estimator: ')]
    assert len(lines) == 1 and str(f) in lines[0] and 'params file' in lines[0], r.stderr
    assert 'Traceback' not in r.stderr
