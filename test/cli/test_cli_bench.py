"""``farm-stereo bench`` as a user runs it: a subprocess writing its report."""

import json
import os
import subprocess
import sys


def _run(*args):
    return subprocess.run([sys.executable, '-m', 'farm_stereo_depth.cli.main', 'bench', *args],
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))


def test_bench_prints_the_table_and_writes_its_report(tmp_path):
    out = tmp_path / 'bench'
    done = _run('--pairs', '1', '--repeats', '1', '--source', 'plane', '--out', str(out))
    assert done.returncode == 0, done.stderr
    text = done.stdout
    assert '| median ms | improved | paper | sift | sgbm |' in text
    assert '| **total** |' in text and 'matches within 1 px' in text
    assert 'improved / sgbm (median totals):' in text and 'OpenCV' in text and 'cores' in text
    assert 'improved total <= 15 ms' in text
    report = json.loads((out / 'bench.json').read_text())
    assert set(report['methods']) == {'improved', 'paper', 'sift', 'sgbm'}
    improved = report['methods']['improved']
    assert improved['median_ms']['total'] > 0 and improved['matches'] > 500
    assert improved['within_1px'] > 0.95  # a plane with exact truth
    assert (out / 'bench.md').read_text() in text


def test_bench_refuses_bad_arguments_without_output(tmp_path):
    out = tmp_path / 'bench'
    done = _run('--pairs', '0', '--out', str(out))
    assert done.returncode != 0
    assert 'positive integer' in done.stderr and 'Traceback' not in done.stderr
    assert not out.exists()
