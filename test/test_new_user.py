"""What a new user trips over (issue 13's list), each held by a test: the tools from a clone
without a sourced workspace, a tool given a world file, the progress bar in a log, the plot's
title, legend and ids, config/ekf.yaml's header and package.xml's dependencies."""
import io
import os
import re
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ar_markers_correction.evaluation.outputs import run_figure
from ar_markers_correction.tools.replay import progress_bar

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SYSTEM_PY = '/usr/bin/python3'


def _clean_env(home):
    """A shell of a user who cloned the repository and sourced nothing."""
    return {'HOME': str(home), 'PATH': '/usr/bin:/bin', 'LANG': 'C.UTF-8'}


@pytest.mark.skipif(not os.path.exists(SYSTEM_PY), reason='no /usr/bin/python3')
def test_tools_run_from_a_clone_and_run_offline_follows_the_world(tmp_path):
    env = _clean_env(tmp_path / 'home')
    world = os.path.join(ROOT, 'config', 'worlds', 'gazebo_sim.yaml')
    bag = str(tmp_path / 'in.bag')

    def tool(*args):
        return subprocess.run([os.path.join(ROOT, 'scripts', args[0])] + list(args[1:]), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              universal_newlines=True, timeout=300)
    p = tool('simulate_bag', '--world', world, '--duration', '30', '--seed', '2', '--out', bag)
    assert p.returncode == 0, p.stderr
    p = tool('run_offline', bag, str(tmp_path / 'default.bag'))
    assert p.returncode == 0, p.stderr
    assert re.search(r"true markers \[24, 25\] are not in the accepted ids", p.stderr)
    n_default = int(re.search(r'(\d+) landmarks', p.stdout).group(1))
    p = tool('run_offline', bag, str(tmp_path / 'world.bag'), '--world', world)
    assert p.returncode == 0, p.stderr
    assert 'WARNING' not in p.stderr
    n_world = int(re.search(r'(\d+) landmarks', p.stdout).group(1))
    assert n_world > n_default            # 24 and 25 are kept with the world's ids
    p = tool('evaluate', str(tmp_path / 'world.bag'), '--world', world, '--no-plot')
    assert p.returncode == 0, p.stderr


def test_progress_bar_writes_a_line_per_quarter_when_not_on_a_terminal():
    out = io.StringIO()
    draw = progress_bar('job', stream=out)
    for k in range(101):
        draw(k / 100.0)
    assert '\r' not in out.getvalue()
    assert out.getvalue().splitlines() == ['  job: %d %%' % p for p in (0, 25, 50, 75, 100)]


def test_progress_bar_draws_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self):
            return True
    out = Tty()
    draw = progress_bar('job', stream=out)
    for k in range(101):
        draw(k / 100.0)
    assert out.getvalue().count('\r') == 101 and out.getvalue().endswith('100 %\n')


def _run():
    t = np.linspace(0.0, 10.0, 50)
    poses = np.stack([2.0 * t / 10.0, 1.0 + 0.0 * t, 0.0 * t], 1)
    track = {'t': t, 'poses': poses, 'n_samples': len(t), 'topic': 'x'}
    truth_map = {21: (0.0, 2.0), 22: (0.15, 0.0), 24: (2.89, 0.9)}
    est = {21: (np.array([0.01, 2.01]), np.eye(2) * 1e-4),
           22: (np.array([0.16, 0.0]), np.eye(2) * 1e-4)}
    return {'truth': track, 'estimate': track, 'odom': track, 'truth_map': truth_map,
            'map': est, 'path': '/tmp/x/output.bag', 'label': 'gazebo_sim/main'}


def test_plot_title_names_the_run_and_each_id_is_written_once():
    pytest.importorskip('matplotlib')
    fig = run_figure(_run())
    ax = fig.axes[0]
    assert ax.get_title().startswith('gazebo_sim/main')
    texts = sorted(t.get_text() for t in ax.texts)
    assert texts == ['21', '22', '24']         # found ones at the landmark, 24 at its marker


def test_the_legend_does_not_cover_marker_21():
    pytest.importorskip('matplotlib')
    fig = run_figure(_run())
    fig.canvas.draw()
    ax = fig.axes[0]
    box = ax.get_legend().get_window_extent()
    for xy in ((0.0, 2.0), (0.01, 2.01)):
        px, py = ax.transData.transform(xy)
        assert not (box.x0 <= px <= box.x1 and box.y0 <= py <= box.y1)


def test_ekf_yaml_header_names_a_node_and_launch_file_that_exist():
    with open(os.path.join(ROOT, 'config', 'ekf.yaml')) as f:
        first = f.readline()
    launch = re.findall(r'launch/(\w+\.launch)', first)
    scripts = re.findall(r'(\w+\.py)', first)
    assert launch and scripts, first
    for name in launch:
        assert os.path.isfile(os.path.join(ROOT, 'launch', name)), name
    for name in scripts:
        assert os.path.isfile(os.path.join(ROOT, 'scripts', name)), name
    node = re.search(r'node (\w+)', first).group(1)
    with open(os.path.join(ROOT, 'launch', launch[0])) as f:
        assert 'name="%s"' % node in f.read()


def _sources():
    for base in ('src', 'scripts'):
        for d, _, files in os.walk(os.path.join(ROOT, base)):
            for name in files:
                if name.endswith('.py') or base == 'scripts':
                    with open(os.path.join(d, name), errors='replace') as f:
                        yield f.read()


def test_package_xml_declares_what_the_code_imports():
    deps = set(e.text for e in ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
               if e.tag.endswith('depend'))
    code = '\n'.join(_sources())
    for pkg in ('cv_bridge', 'tf2_geometry_msgs'):
        assert pkg not in deps and not re.search(r'^\s*(from|import) %s' % pkg, code, re.M)
    assert re.search(r'^\s*import nbformat', code, re.M) and 'python3-nbformat' in deps
    assert re.search(r'^\s*import genpy', code, re.M) and 'genpy' in deps
