"""The parameter reference: ``docs/parameters.md`` and the ``config/`` defaults, from the
options tables.

    options_doc [--check]     write docs/parameters.md (--check: exit 1 if it is out of date)

Each node's parameters are declared once, as :class:`core.options.OptionTable` s beside the
code that reads them; :data:`NODES` lists, per node, its tables and the ``config/`` file that
holds its defaults. ``test/test_options.py`` checks that every option is in that file with
its default, that the file has no unknown key, and that ``docs/parameters.md`` is what
:func:`markdown` writes.
"""
import argparse
import sys

from ar_markers_correction.paths import share_path


def nodes():
    """``[(node, config file or None, [tables])]`` of every node's options tables."""
    from ar_markers_correction.core import odom_noise, pipeline
    from ar_markers_correction.nodes import params
    return [
        ('turtlebotEKF.py (turtlebotEKF)', 'config/ekf.yaml',
         [params.EKF_NODE] + _split(pipeline.OPTIONS)),
        ('odomNoise.py (odomNoise)', 'config/odom_noise.yaml',
         [odom_noise.OPTIONS, params.ODOM_NOISE_NODE]),
        ('dataGetter.py (ar_marker_corrector)', 'config/corrector.yaml', [params.CORRECTOR]),
        ('aruco_detector.py (ar_detector)', 'config/detector.yaml', [params.DETECTOR]),
        ('simulator_node.py (simulator)', None, _split(params.SIMULATOR)),
        ('corrected_markers_viz.py', None, [params.CORRECTED_VIZ]),
        ('aruco_ros_adapter.py', None, [params.ARUCO_ROS_ADAPTER]),
    ]


def _split(table):
    """A combined table as one table per group, in order of first appearance."""
    from ar_markers_correction.core.options import OptionTable
    groups = []
    for opt in table:
        if opt.group not in groups:
            groups.append(opt.group)
    return [OptionTable(g, [o for o in table if o.group == g]) for g in groups]


def _value(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return "''" if v == '' else v
    if isinstance(v, (list, tuple)):
        return '[%s]' % ', '.join(_value(x) for x in v)
    text = repr(v)
    if isinstance(v, float) and 'e' in text and '.' not in text.split('e')[0]:
        text = text.replace('e', '.0e')      # YAML 1.1 reads 1e-08 as a string
    return text


def markdown():
    """The text of ``docs/parameters.md``."""
    out = ['# Parameters', '',
           'Generated from the options tables by `scripts/options_doc` (do not edit by hand;',
           '`test/test_options.py` checks it). Each node reads these as private ROS parameters;',
           'the defaults are also in the `config/` file named under the node. *Experimental*:',
           'off by default, kept for studies and comparisons, not for the robot.', '']
    for node, config, tables in nodes():
        out += ['## %s' % node, '', ('Defaults: `%s`.' % config) if config else
                'Defaults: in the table (no config file; launch files set what they change).', '']
        for table in tables:
            out += ['### %s' % table.title, '', '| parameter | default | allowed | meaning |',
                    '|---|---|---|---|']
            for o in table:
                allowed = ' \\| '.join(_value(c) for c in o.choices) if o.choices else (
                    '%d numbers' % o.shape if o.shape else '')
                doc = o.doc.replace('|', '\\|') + (' *(experimental)*' if o.experimental else '')
                out.append('| `%s` | `%s` | %s | %s |' % (o.name, _value(o.default), allowed, doc))
            out.append('')
    return '\n'.join(out).rstrip() + '\n'


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--check', action='store_true', help='only check docs/parameters.md')
    args = ap.parse_args(argv)
    path = share_path('docs', 'parameters.md')
    text = markdown()
    if args.check:
        with open(path) as f:
            same = f.read() == text
        print('%s is %s' % (path, 'up to date' if same else 'OUT OF DATE: run scripts/options_doc'))
        return 0 if same else 1
    with open(path, 'w') as f:
        f.write(text)
    print('wrote %s' % path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
