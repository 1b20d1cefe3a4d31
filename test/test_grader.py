"""The practice grader (ar_markers_correction.evaluation.grader, tools.grade_practice).

* the reference implementation (the package's classes, re-exported by
  test/data/practice_reference.py) scores full marks, exit status 0;
* the untouched skeleton (practice/student_template.py) scores zero with a readable report;
* a copy of the reference with one seeded bug (a sign flipped in H of the SLAM class) fails
  exactly the checks that depend on H;
* exceptions, slow methods and import errors are failures in the report, not crashes;
* the simulated run of the practice and the pipeline over it.

The notebook and the skeletons: test_practice_notebook.py.
"""
import io
import os
import shutil
import textwrap

import numpy as np

from ar_markers_correction import filters
from ar_markers_correction.evaluation.grader.checks import SLAM, check_names
from ar_markers_correction.evaluation.grader.load import load_student, reference_classes
from ar_markers_correction.evaluation.grader.report import grade, grade_file
from ar_markers_correction.evaluation.grader.simulated_run import practice_run, run_filters
from ar_markers_correction.tools.grade_practice import main as grade_practice_main

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TEMPLATE = os.path.join(ROOT, 'practice', 'student_template.py')
REFERENCE = os.path.join(HERE, 'data', 'practice_reference.py')

H_ROW_OLD = 'H_c = np.array([[-c, -sn, -sn * dlx + c * dly, c, sn],'
H_ROW_BUG = 'H_c = np.array([[-c, -sn, -sn * dlx + c * dly, c, -sn],'
H_DEPENDENT = {'TurtlebotEkfSlam: calculate_H',
               'TurtlebotEkfSlam: update (a compatible landmark)',
               'TurtlebotEkfSlam: update wraps the robot angle',
               'Whole run: EKF-SLAM on the simulated run'}


def run_main(argv):
    out = io.StringIO()
    rc = grade_practice_main(argv, stream=out)
    return rc, out.getvalue()


def buggy_copy(tmp_path, old, new, module='slam.py'):
    """A student file re-exporting a copy of the package's filters with one substitution."""
    name = 'buggy_filters_%s' % ''.join(c for c in tmp_path.name if c.isalnum())
    pkg = tmp_path / name          # a name per copy: Python caches imported packages by name
    shutil.copytree(os.path.dirname(filters.__file__), str(pkg),
                    ignore=shutil.ignore_patterns('__pycache__'))
    slam = pkg / module
    src = slam.read_text()
    assert src.count(old) == 1, 'the seeded bug no longer matches %s' % module
    slam.write_text(src.replace(old, new))
    student = tmp_path / 'student.py'
    student.write_text(textwrap.dedent('''\
        import os, sys
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from %s import (ExtendedKalmanFilter, TurtlebotEkfSlam,
                        TurtlebotVelocityEkf, VelocityIntegrator)
        ''' % name))
    return str(student)


def test_reference_scores_full_marks():
    rc, out = run_main([REFERENCE])
    total = len(check_names())
    assert rc == 0, out
    assert 'Score: %d/%d - full marks' % (total, total) in out
    assert 'FAIL' not in out
    assert 'Notes' not in out          # the reference has the template's signatures


def test_skeleton_scores_zero_with_a_readable_report():
    rc, out = run_main([TEMPLATE])
    assert rc == 1
    assert 'Score: 0/%d' % len(check_names()) in out
    assert 'PASS' not in out
    assert 'Traceback' not in out
    report = grade_file(TEMPLATE)
    assert report.passed == 0 and report.total == len(check_names())
    for r in report.results:
        assert r.message, r                       # every failure says why
        assert '\n' not in r.message
    msg = dict(((r.section, r.name), r.message) for r in report.results)
    assert 'not implemented yet?' in msg[('TurtlebotVelocityEkf', 'calculate_A')]
    assert 'returned None' in msg[(SLAM, 'compatibilityTest rejects z^T Z^-1 z = 10 > '
                                         '9.21 (99 %, 2 dof)')]


def test_seeded_bug_fails_exactly_the_checks_that_depend_on_it(tmp_path):
    student = buggy_copy(tmp_path, H_ROW_OLD, H_ROW_BUG)
    report = grade_file(student)
    assert set(report.failed_names()) == H_DEPENDENT, report.text()
    text = report.text()
    # the first wrong number of H, its index and the expected value
    line = [ln for ln in text.splitlines() if 'FAIL  calculate_H' in ln][0]
    assert 'calculate_H(...)[0, 6] = ' in line and ', expected -' in line, line
    assert "column 6 is landmark 1's y" in line, line          # H of landmark s = 1
    run_line = [ln for ln in text.splitlines() if 'simulated run' in ln][0]
    assert 'ATE' in run_line and 'reference' in run_line


def test_exceptions_none_shapes_and_slow_methods_are_failures(tmp_path):
    student = tmp_path / 'half_done.py'
    student.write_text(textwrap.dedent('''\
        import time
        import numpy as np
        from ar_markers_correction import filters as f

        ExtendedKalmanFilter = f.ExtendedKalmanFilter

        class TurtlebotVelocityEkf(f.TurtlebotVelocityEkf):
            def calculate_A(self, inc_t=0.0, u=None):
                raise ValueError('not done')

            def calculate_W(self, inc_t=0.0, u=None):
                return np.eye(3).reshape(9) * inc_t          # wrong shape

        class VelocityIntegrator(f.VelocityIntegrator):
            def calculate_B(self, inc_t=0.0, u=None):
                time.sleep(3.0)                              # over the time budget
                return f.VelocityIntegrator.calculate_B(self, inc_t, u)

        class TurtlebotEkfSlam(f.TurtlebotEkfSlam):
            def calculate_G_y(self, y_):
                return None
        '''))
    classes, notes = load_student(str(student))
    assert not notes
    report = grade(classes, run=False, timeout=1.0, student_files=[str(student)])
    msg = dict(((r.section, r.name), r.message) for r in report.results if not r.passed)
    a = msg[('TurtlebotVelocityEkf', 'calculate_A')]
    assert a.startswith('raised ValueError: not done') and 'half_done.py, line 9' in a, a
    assert 'has shape (9,), expected (3, 3)' in msg[('TurtlebotVelocityEkf', 'calculate_W')]
    assert 'did not finish within 1 s' in msg[('VelocityIntegrator', 'calculate_B')]
    assert 'is None' in msg[('TurtlebotEkfSlam', 'calculate_G_y')]
    assert ('TurtlebotEkfSlam', 'state_augmentation') in msg
    assert ('TurtlebotEkfSlam', 'calculate_H') not in msg


def test_a_file_that_does_not_import_is_reported(tmp_path):
    bad = tmp_path / 'broken.py'
    bad.write_text('import numpy as np\n\nclass ExtendedKalmanFilter(object)\n    pass\n')
    rc, out = run_main([str(bad), '--no-run'])
    assert rc == 1
    assert 'SyntaxError' in out and 'line 3' in out
    assert 'Score: 0/' in out and 'Traceback' not in out
    rc, _ = run_main([str(tmp_path / 'missing.py')])
    assert rc == 2


def test_practice_run_and_run_filters():
    data = practice_run('cirs_real', seed=1, duration=20.0)
    assert practice_run('cirs_real', seed=1, duration=20.0) is data     # cached
    assert data.truth.shape == data.odom_twist.shape == (len(data.t), 3)
    assert np.allclose(data.odom_pose[0], data.truth[0])
    assert data.frames and all(len(m[1]) == 2 and m[2].shape == (2, 2)
                               for _, ms in data.frames for m in ms)
    res = run_filters(data, reference_classes())
    assert res['pose'].shape == data.truth.shape
    assert res['ate'] < 0.05, res['ate']
    assert set(res['landmarks']) <= set(int(i) for i in data.marker_ids)
    assert len(res['landmarks']) >= 3


def test_the_run_check_bounds_the_nees(tmp_path):
    # the package's filters with a covariance reported half as large: same ATE, NEES doubled
    student = tmp_path / 'overconfident.py'
    student.write_text(textwrap.dedent('''\
        from ar_markers_correction.filters import (ExtendedKalmanFilter, TurtlebotVelocityEkf,
                                                   VelocityIntegrator)
        from ar_markers_correction.filters import TurtlebotEkfSlam as _Slam


        class TurtlebotEkfSlam(_Slam):
            def get_P(self):
                return 0.5 * _Slam.get_P(self)
        '''))
    report = grade_file(str(student))
    run = [r for r in report.results if 'simulated run' in r.name][0]
    assert not run.passed and 'NEES' in run.message, run.message
    ref = [r for r in grade_file(REFERENCE).results if 'simulated run' in r.name][0]
    assert ref.passed and 'pose NEES' in ref.message, ref.message


def failures(report):
    return dict(('%s: %s' % (r.section, r.name), r.message) for r in report.results
                if not r.passed)


def test_a_missing_wrap_after_the_update_is_named(tmp_path):
    student = buggy_copy(tmp_path, 'x_new = self._wrap_state(x + K.dot(z))',
                         'x_new = x + K.dot(z)')
    failed = failures(grade_file(student))
    msg = failed['TurtlebotEkfSlam: update wraps the robot angle']
    assert 'after the update' in msg and 'wrap' in msg, msg


def test_a_missing_joseph_term_is_named(tmp_path):
    student = buggy_copy(tmp_path, 'P_new = _symmetrize(I_KH.dot(self.P).dot(I_KH.T) + '
                                   'K.dot(R).dot(K.T))',
                         'P_new = _symmetrize(I_KH.dot(self.P).dot(I_KH.T))', module='ekf.py')
    failed = failures(grade_file(student))
    msg = [m for k, m in failed.items() if k.startswith('ExtendedKalmanFilter')
           and k.endswith(': update')][0]
    assert 'K R K^T' in msg and 'Joseph' in msg, msg
