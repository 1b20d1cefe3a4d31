"""Grade a student's EKF-SLAM practice against the package's filters (ROS-free).

::

    grade_practice student.py            # a Python file (what ``~filter_file`` takes)
    grade_practice practice.ipynb        # or the practice notebook itself

The student's classes (``ExtendedKalmanFilter``, ``TurtlebotVelocityEkf``,
``VelocityIntegrator``, ``TurtlebotEkfSlam``, with the names and signatures of
``practice/student_template.py``) are run method by method against the reference
implementation, :mod:`ar_markers_correction.filters`, on seeded random inputs:

* the generic filter on a test model of the grader's own (so only the student's
  ``get_x``/``get_P``, ``prediction``, ``update`` and ``compatibilityTest`` are tested);
* every model hook (``calculate_f, _A, _B, _W, _h, _H``, and ``calculate_g, _G_R, _G_y``
  of the SLAM filter), each class's prediction / update, the chi-square gate (a compatible
  innovation accepted, an incompatible one rejected and the state left alone), the state
  augmentation;
* a whole simulated run (world ``cirs_real``, 30 s): the student's classes in
  :class:`~ar_markers_correction.core.pipeline.EkfSlamPipeline`; it passes when its
  absolute trajectory error (ATE, RMS of the position error) is at most
  ``RUN_ATE_FACTOR`` times the reference run's plus ``RUN_ATE_MARGIN``.

Each check says PASS or FAIL; a failure names the first wrong number, where it is (array
index) and the expected value.  Exceptions, ``None`` returns and wrong shapes are failures,
never a crash; each check runs in a worker thread with a time budget, so an endless loop
costs a FAIL, not the session.  The score is passed/total; the exit status is 0 only for
full marks (1 otherwise, 2 when there is no such file).

Which cells of a notebook are the student's classes: the code cells tagged ``practice``
(the practice notebook tags its skeleton cells so); in a notebook without that tag, every
code cell that defines a class, plus the cells that only import.  Cells tagged
``skip-grading`` never run.  IPython magics (``%...``, ``!...``) are skipped.

The module also holds what the notebook needs to run the student's classes on the bundled
simulated run: :func:`practice_run` (the simulator's run through the odometry noise and the
marker corrector, ROS-free) and :func:`run_filters` (the pipeline over it).
"""
import argparse
import ast
import collections
import copy
import importlib.util
import inspect
import math
import os
import sys
import threading
import time
import traceback
import warnings

import numpy as np

from ar_markers_correction.paths import SOURCE_ROOT

from ar_markers_correction import filters as _reference_filters
from ar_markers_correction.core.corrector import MarkerCorrector, transform_marker
from ar_markers_correction.core.pipeline import EkfSlamPipeline
from ar_markers_correction.evaluation.metrics import ate
from ar_markers_correction.core.odom_noise import NoisyOdometry
from ar_markers_correction.sim.simulator import load_world, simulate

__all__ = [
    'CLASS_NAMES', 'PRACTICE_METHODS', 'StudentLoadError', 'Result', 'Report',
    'reference_classes', 'load_student', 'notebook_cells', 'export_notebook',
    'classes_from_namespace', 'signature_differences', 'grade', 'practice_run',
    'run_filters', 'PracticeRun', 'main',
]

#: The classes of the practice, in the order the notebook builds them.
CLASS_NAMES = ('ExtendedKalmanFilter', 'TurtlebotVelocityEkf', 'VelocityIntegrator',
               'TurtlebotEkfSlam')

#: The methods of each class in the practice skeleton (signatures as in the package).
PRACTICE_METHODS = collections.OrderedDict([
    ('ExtendedKalmanFilter', ('__init__', 'get_x', 'get_P', 'prediction', 'update',
                              'compatibilityTest', 'calculate_f', 'calculate_A',
                              'calculate_B', 'calculate_W', 'calculate_h', 'calculate_H')),
    ('TurtlebotVelocityEkf', ('__init__', 'calculate_f', 'calculate_A', 'calculate_B',
                              'calculate_W', 'calculate_h', 'calculate_H')),
    ('VelocityIntegrator', ('__init__', 'reset', 'calculate_f', 'calculate_A', 'calculate_B',
                            'calculate_W')),
    ('TurtlebotEkfSlam', ('__init__', 'calculate_f', 'calculate_A', 'calculate_B',
                          'calculate_W', 'calculate_h', 'calculate_H', 'calculate_g',
                          'calculate_G_R', 'calculate_G_y', 'state_augmentation',
                          'update_batch')),
])

#: The whole-run check passes when ATE <= RUN_ATE_FACTOR * reference ATE + RUN_ATE_MARGIN.
RUN_ATE_FACTOR = 1.2
RUN_ATE_MARGIN = 0.005          # m
#: Default simulated run of the grader: world, seed, length (s).
RUN_WORLD = 'cirs_real'
RUN_SEED = 1
RUN_DURATION = 30.0
#: Time budgets (s) of one method check and of the whole run.
CHECK_TIMEOUT = 10.0
RUN_TIMEOUT = 300.0
#: Tolerances of the number comparisons.
RTOL = 1e-6
ATOL = 1e-9

NOTEBOOK_TAG = 'practice'
SKIP_TAG = 'skip-grading'


class StudentLoadError(Exception):
    """The student's file could not be read or imported (the message says why)."""


class CheckFailure(Exception):
    """A check failed; the message is what the report prints."""


class CheckTimeout(Exception):
    """A check ran out of its time budget."""


#: One line of the report: ``section`` (class), ``name`` (method / what), ``passed``,
#: ``message`` (why it failed, or a note), ``seconds``.
Result = collections.namedtuple('Result', ['section', 'name', 'passed', 'message', 'seconds'])


def reference_classes():
    """``{name: class}`` of the package's filters (the reference implementation)."""
    return collections.OrderedDict((n, getattr(_reference_filters, n)) for n in CLASS_NAMES)


def classes_from_namespace(namespace):
    """The practice classes found in a namespace (a module's ``vars()``, ``globals()``)."""
    return collections.OrderedDict((n, namespace[n]) for n in CLASS_NAMES
                                   if isinstance(namespace.get(n), type))


# ------------------------------------------------------------------------------------------
# Loading the student's classes
# ------------------------------------------------------------------------------------------

def _short_path(path):
    """``path`` relative to the working directory when that is shorter."""
    if path.startswith('<') or not os.path.isabs(path):
        return path
    rel = os.path.relpath(path)
    return rel if len(rel) < len(path) else os.path.normpath(path)


def _describe_exception(exc, files=None):
    """One line: ``ValueError: ... (file, line N, in f: `code`)`` at the innermost frame of
    one of ``files`` (the student's), else at the innermost frame."""
    if isinstance(exc, SyntaxError):
        return 'SyntaxError: %s (%s, line %s: `%s`)' % (
            exc.msg, exc.filename, exc.lineno, (exc.text or '').strip())
    text = '%s: %s' % (type(exc).__name__, exc) if str(exc) else type(exc).__name__
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if files and f.filename in files]
    frame = mine[-1] if mine else (frames[-1] if frames else None)
    if frame is None:
        return text
    where = '%s, line %d, in %s' % (_short_path(frame.filename), frame.lineno, frame.name)
    if frame.line:
        where += ': `%s`' % frame.line.strip()
    return '%s (%s)' % (text, where)


def _in_thread(func, timeout):
    """Run ``func()`` in a daemon thread; return its value, raise its exception, or raise
    :class:`CheckTimeout` after ``timeout`` s (the thread is then left behind)."""
    box = {}

    def target():
        try:
            with np.errstate(all='ignore'):
                box['value'] = func()
        except BaseException as e:  # noqa: B902 - a student's sys.exit() is a failure too
            box['error'] = e

    worker = threading.Thread(target=target, name='grader-check')
    worker.daemon = True
    worker.start()
    worker.join(timeout)
    if worker.is_alive():
        raise CheckTimeout('did not finish within %.0f s (an endless loop?)' % timeout)
    if 'error' in box:
        raise box['error']
    return box.get('value')


def _load_py(path):
    name = 'student_practice_%d' % (abs(hash(os.path.abspath(path))) % 10 ** 8)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise StudentLoadError('%s is not a Python file' % path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except BaseException as e:  # noqa: B902
        raise StudentLoadError('importing %s failed: %s'
                               % (path, _describe_exception(e, {path})))
    return vars(module), []


def _strip_magics(source):
    return '\n'.join('' if line.lstrip().startswith(('%', '!')) else line
                     for line in source.splitlines())


def _is_class_or_import_cell(source):
    """True when the cell defines a class, or holds only imports."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return 'class ' in source      # a broken class cell: run it and report the error
    body = tree.body
    if any(isinstance(n, ast.ClassDef) for n in body):
        return True
    return bool(body) and all(isinstance(n, (ast.Import, ast.ImportFrom)) for n in body)


def notebook_cells(path):
    """The code cells of notebook ``path`` that define the student's classes.

    Returns
    -------
    list of (int, str)
        ``(cell index, source without IPython magics)``, in notebook order.
    """
    try:
        import nbformat
    except ImportError:
        raise StudentLoadError('reading a notebook needs nbformat (apt install python3-nbformat '
                               'or pip install nbformat); or grade an exported .py file')
    try:
        nb = nbformat.read(path, as_version=4)
    except Exception as e:  # noqa: B902 - any unreadable notebook
        raise StudentLoadError('%s is not a readable notebook: %s' % (path, e))
    code = [(i, c) for i, c in enumerate(nb.cells) if c.get('cell_type') == 'code']

    def tags(cell):
        return set(cell.get('metadata', {}).get('tags', []) or [])

    tagged = [(i, c) for i, c in code if NOTEBOOK_TAG in tags(c)]
    if tagged:
        chosen = tagged
    else:
        chosen = [(i, c) for i, c in code
                  if SKIP_TAG not in tags(c) and _is_class_or_import_cell(_strip_magics(c.source))]
    return [(i, _strip_magics(c.source)) for i, c in chosen if SKIP_TAG not in tags(c)]


def _load_notebook(path):
    namespace = {'__name__': 'student_notebook', '__file__': path}
    notes = []
    for index, source in notebook_cells(path):
        filename = '%s (cell %d)' % (path, index)
        try:
            exec(compile(source, filename, 'exec'), namespace)
        except BaseException as e:  # noqa: B902
            notes.append('cell %d did not run: %s' % (index, _describe_exception(e, {filename})))
    return namespace, notes


def load_student(path, timeout=60.0):
    """Import the student's classes from a ``.py`` file or a ``.ipynb`` notebook.

    Returns
    -------
    classes : OrderedDict
        ``{name: class}`` for the names of :data:`CLASS_NAMES` found.
    notes : list of str
        Problems met while loading (a notebook cell that raised, ...).

    Raises
    ------
    StudentLoadError
        The file is missing, unreadable, or its import raised.
    """
    if not os.path.isfile(path):
        raise StudentLoadError('no such file: %s' % path)
    loader = _load_notebook if path.endswith('.ipynb') else _load_py
    try:
        namespace, notes = _in_thread(lambda: loader(path), timeout)
    except CheckTimeout:
        raise StudentLoadError('loading %s did not finish within %.0f s' % (path, timeout))
    classes = classes_from_namespace(namespace)
    missing = [n for n in CLASS_NAMES if n not in classes]
    if missing:
        notes.append('%s defines no class %s' % (path, ', '.join(missing)))
    return classes, notes


def export_notebook(path, out_path):
    """Write the student's class cells of notebook ``path`` to the Python file ``out_path``
    (what ``corrector.launch filter_file:=...`` and the grader take)."""
    cells = notebook_cells(path)
    with open(out_path, 'w') as f:
        f.write('"""EKF-SLAM practice classes exported from %s."""\n'
                % os.path.basename(path))
        for index, source in cells:
            f.write('\n# --- notebook cell %d\n%s\n' % (index, source.rstrip()))
    return len(cells)


def signature_differences(classes, reference=None):
    """Methods of the practice whose signature differs from the reference, or are missing.

    Returns
    -------
    list of str
        One readable line per difference (empty: all as in the template).
    """
    reference = reference or reference_classes()
    out = []
    for cname, methods in PRACTICE_METHODS.items():
        cls = classes.get(cname)
        if cls is None:
            continue
        for m in methods:
            theirs = getattr(cls, m, None)
            if theirs is None:
                out.append('%s has no method %s (copy it from the template)' % (cname, m))
                continue
            try:
                got = inspect.signature(theirs)
                want = inspect.signature(getattr(reference[cname], m))
            except (TypeError, ValueError):
                continue
            if str(got) != str(want):
                out.append('%s.%s%s differs from the template\'s %s%s' % (cname, m, got, m, want))
    return out


# ------------------------------------------------------------------------------------------
# Comparing numbers
# ------------------------------------------------------------------------------------------

def _index_text(idx):
    return '[%s]' % ', '.join(str(int(i)) for i in idx)


def _expect(what, got, expected, angles=(), initial=None, rtol=RTOL, atol=ATOL):
    """Raise :class:`CheckFailure` unless ``got`` equals ``expected`` (array, tolerances).

    ``angles``: indices of a 1-D vector compared modulo 2 pi.  ``initial``: the value before
    the call, to say "unchanged" when nothing happened.
    """
    exp = np.asarray(expected, dtype=float)
    if got is None:
        raise CheckFailure('%s is None, expected an array of shape %s (not implemented yet?)'
                           % (what, exp.shape))
    try:
        g = np.array(got, dtype=float)
    except (TypeError, ValueError):
        raise CheckFailure('%s is a %s, expected an array of shape %s'
                           % (what, type(got).__name__, exp.shape))
    unchanged = ''
    if initial is not None:
        ini = np.asarray(initial, dtype=float)
        if ini.shape == g.shape and np.array_equal(g, ini):
            unchanged = '; unchanged by the call (not implemented yet?)'
    if g.shape != exp.shape:
        hint = unchanged
        if g.size == exp.size:
            hint = ' (the right number of entries: reshape it, e.g. np.array(...).reshape(%s))' % (
                exp.shape,)
        raise CheckFailure('%s has shape %s, expected %s%s' % (what, g.shape, exp.shape, hint))
    diff = g - exp
    if len(angles) and diff.ndim == 1:
        diff[list(angles)] = (diff[list(angles)] + np.pi) % (2 * np.pi) - np.pi
    bad = ~(np.abs(diff) <= atol + rtol * np.abs(exp))
    if not bad.any():
        return
    idx = tuple(np.argwhere(bad)[0])
    msg = '%s%s = %.6g, expected %.6g' % (what, _index_text(idx), g[idx], exp[idx])
    if bad.sum() > 1:
        msg += ' (%d of %d entries wrong)' % (bad.sum(), bad.size)
    raise CheckFailure(msg + unchanged)


def _accepted(value, what):
    """``value`` of an update / compatibilityTest as a bool; None is an error."""
    if value is None:
        raise CheckFailure('%s returned None; return True or False' % what)
    return bool(getattr(value, 'accepted', value))


# ------------------------------------------------------------------------------------------
# Random inputs
# ------------------------------------------------------------------------------------------

def _spd(rng, n, scale=0.05):
    a = rng.randn(n, n)
    return scale * (a.dot(a.T) / n + 0.2 * np.eye(n))


def _slam_state(rng, k=3):
    pose = [rng.uniform(0.2, 2.8), rng.uniform(0.2, 2.8), rng.uniform(-3.0, 3.0)]
    lm = rng.uniform(0.0, 3.0, 2 * k)
    return np.concatenate([pose, lm]), _spd(rng, 3 + 2 * k, 0.02)


def _innovation(rng, Z, d2):
    """An innovation ``z`` with ``z^T Z^-1 z = d2``."""
    e = rng.randn(Z.shape[0])
    e /= np.linalg.norm(e)
    return math.sqrt(d2) * np.linalg.cholesky(Z).dot(e)


# The grader's own model for the generic filter: a unicycle (x, y, yaw), u = [v, w], two
# noise inputs, and a non-linear 2-D measurement.
def _probe_f(self, inc_t=0.0, u=None):
    x = self.x
    return np.array([x[0] + inc_t * u[0] * math.cos(x[2]), x[1] + inc_t * u[0] * math.sin(x[2]),
                     x[2] + inc_t * u[1]])


def _probe_A(self, inc_t=0.0, u=None):
    x = self.x
    return np.array([[1.0, 0.0, -inc_t * u[0] * math.sin(x[2])],
                     [0.0, 1.0, inc_t * u[0] * math.cos(x[2])],
                     [0.0, 0.0, 1.0]])


def _probe_W(self, inc_t=0.0, u=None):
    c, s = math.cos(self.x[2]), math.sin(self.x[2])
    return np.array([[inc_t * c, 0.0], [inc_t * s, 0.0], [0.0, inc_t]])


def _probe_h(self, s=None):
    x = self.x
    return np.array([0.5 * x[0] ** 2 + x[1], x[1] * math.cos(x[2])])


def _probe_H(self, s=None):
    x = self.x
    return np.array([[x[0], 1.0, 0.0], [0.0, math.cos(x[2]), -x[1] * math.sin(x[2])]])


_PROBE_HOOKS = {'calculate_f': _probe_f, 'calculate_A': _probe_A, 'calculate_B': _probe_W,
                'calculate_W': _probe_W, 'calculate_h': _probe_h, 'calculate_H': _probe_H}


def _probe_class(base):
    return type('GraderTestModel', (base,), dict(_PROBE_HOOKS))


def _jacobians_after_f_hint(student_P, ref_copy, inc_t, u, Q):
    """The hint when the student's P is what A and W evaluated AFTER x = f(x, u) give."""
    try:
        r = copy.deepcopy(ref_copy)
        P = r.P.copy()
        r.x = np.asarray(r.calculate_f(inc_t, u), dtype=float)
        A = np.asarray(r.calculate_A(inc_t, u))
        W = np.asarray(r.calculate_W(inc_t, u))
        alt = A.dot(P).dot(A.T) + W.dot(Q).dot(W.T)
        if np.allclose(np.asarray(student_P, dtype=float), alt, rtol=1e-6, atol=1e-12):
            return ('; that is P with A and W taken after x = f(x, u): compute A and W '
                    'first, at the state the motion starts from')
    except Exception:  # noqa: B902 - only a hint
        pass
    return ''


# ------------------------------------------------------------------------------------------
# The checks
# ------------------------------------------------------------------------------------------

class _Context(object):
    """What every check gets: the classes, the seed, the run options."""

    def __init__(self, student, reference, seed, run_options, files=()):
        self.files = set(files)
        self.student = student
        self.reference = reference
        self.seed = seed
        self.run_options = run_options

    def cls(self, name):
        c = self.student.get(name)
        if c is None:
            raise CheckFailure('no class %s in the file' % name)
        return c

    def rng(self, key):
        # crc-free stable seed from the check's name: checks do not depend on their order
        h = sum((i + 1) * ord(ch) for i, ch in enumerate(key))
        return np.random.RandomState((self.seed * 1000003 + h) % (2 ** 31))


_CHECKS = []


def _check(section, name):
    def deco(func):
        _CHECKS.append((section, name, func))
        return func
    return deco


EKF = 'ExtendedKalmanFilter (on the grader\'s test model)'
VEL = 'TurtlebotVelocityEkf'
INT = 'VelocityIntegrator'
SLAM = 'TurtlebotEkfSlam'
RUN = 'Whole run'


def _generic_pair(ctx, rng, gate_probability=None, angle=True):
    x = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-2.5, 2.5)])
    P = _spd(rng, 3)
    mask = [False, False, True] if angle else None
    student = _probe_class(ctx.cls('ExtendedKalmanFilter'))(x.copy(), P.copy(), mask,
                                                             gate_probability)
    reference = _probe_class(ctx.reference['ExtendedKalmanFilter'])(x.copy(), P.copy(), mask,
                                                                    gate_probability)
    return student, reference, x, P


@_check(EKF, 'get_x / get_P')
def _check_get(ctx):
    s, _, x, P = _generic_pair(ctx, ctx.rng('get'))
    for name, value in (('get_x', x), ('get_P', P)):
        got = getattr(s, name)()
        _expect('%s()' % name, got, value)
        got[...] = 99.0
        _expect('%s() after changing the array it returned' % name, getattr(s, name)(), value)


@_check(EKF, 'prediction')
def _check_generic_prediction(ctx):
    rng = ctx.rng('generic prediction')
    s, r, x, P = _generic_pair(ctx, rng)
    t, Q = rng.uniform(0.1, 0.5), _spd(rng, 2)
    u = np.array([rng.uniform(0.2, 1.0), rng.uniform(-1, 1)])
    before = copy.deepcopy(r)
    s.prediction(t, u.copy(), Q.copy())
    r.prediction(t, u.copy(), Q.copy())
    _expect('x', s.x, r.x, angles=[2], initial=x)
    try:
        _expect('P', s.P, r.P, initial=P)
    except CheckFailure as e:
        raise CheckFailure(str(e) + _jacobians_after_f_hint(s.P, before, t, u, Q))


@_check(EKF, 'prediction wraps the angles of normalize_angle')
def _check_generic_wrap(ctx):
    rng = ctx.rng('generic wrap')
    s, r, _, _ = _generic_pair(ctx, rng)
    for f in (s, r):
        f.x[2] = math.pi - 0.05
    x = r.x.copy()
    u, Q = np.array([0.5, 1.0]), _spd(rng, 2)
    s.prediction(0.2, u.copy(), Q.copy())
    r.prediction(0.2, u.copy(), Q.copy())
    _expect('x', s.x, r.x, angles=[2], initial=x)
    got = float(np.asarray(s.x, dtype=float)[2])
    if not -math.pi <= got <= math.pi:
        raise CheckFailure('x[2] = %.6g after the prediction, expected %.6g: x[2] is flagged in '
                           'normalize_angle, wrap it to [-pi, pi) (wrap_angle)'
                           % (got, r.x[2]))


@_check(EKF, 'update')
def _check_generic_update(ctx):
    rng = ctx.rng('generic update')
    s, r, x, P = _generic_pair(ctx, rng)
    R = _spd(rng, 2, 0.01)
    y = _probe_h(r) + 0.05 * rng.randn(2)
    got = s.update(y.copy(), R.copy())
    r.update(y.copy(), R.copy())
    _expect('x', s.x, r.x, angles=[2], initial=x)
    _expect('P', s.P, r.P, initial=P)
    if not _accepted(got, 'update'):
        raise CheckFailure('update applied the measurement but returned False')


@_check(EKF, 'compatibilityTest without a gate accepts everything')
def _check_generic_nogate(ctx):
    rng = ctx.rng('generic nogate')
    s, _, _, _ = _generic_pair(ctx, rng, gate_probability=None)
    Z = _spd(rng, 2)
    if not _accepted(s.compatibilityTest(_innovation(rng, Z, 1.0e4), Z), 'compatibilityTest'):
        raise CheckFailure('with gate_probability None every innovation is compatible '
                           '(the velocity filter has no gate), got False')


def _hook_check(section, cname, hooks, make_state, args_of):
    """Register one check per hook: the student's and the reference's on the same state."""
    for hook in hooks:
        def run(ctx, hook=hook):
            rng = ctx.rng('%s.%s' % (cname, hook))
            state = make_state(rng)
            s = _construct(ctx.cls(cname), cname, state)
            r = _construct(ctx.reference[cname], cname, state)
            args = args_of(rng, hook, state)
            expected = getattr(r, hook)(*copy.deepcopy(args))
            got = getattr(s, hook)(*copy.deepcopy(args))
            try:
                _expect('%s(...)' % hook, got, expected)
            except CheckFailure as e:
                raise CheckFailure(str(e) + _hook_hint(cname, hook, got, s, r, args))
        _check(section, hook)(run)


def _construct(cls, cname, state):
    x, P = state
    if cname == 'VelocityIntegrator':
        f = cls()
        f.x = np.array(x, dtype=float)
        f.P = np.array(P, dtype=float)
        return f
    return cls(np.array(x, dtype=float), np.array(P, dtype=float))


def _hook_hint(cname, hook, got, s, r, args):
    try:
        g = np.asarray(got, dtype=float)
        if cname == 'VelocityIntegrator' and hook == 'calculate_A' and np.allclose(g, np.eye(3)):
            return ('; A = I is the thesis\' simplification: B depends on dpsi, so '
                    'A[0, 2] = -t (sin(dpsi) vx + cos(dpsi) vy), A[1, 2] = t (cos(dpsi) vx - '
                    'sin(dpsi) vy)')
        if cname == 'VelocityIntegrator' and hook == 'calculate_f':
            alt = r.calculate_A(*args).dot(r.x) + r.calculate_B(*args).dot(args[1])
            if np.allclose(g, alt):
                return '; that is A x + B u: this model is f = x + B u'
        if cname == 'TurtlebotEkfSlam' and hook == 'calculate_A' and g.ndim == 2 \
                and g.shape[0] > 4 and g[-1, -2] == 1.0:
            return ('; the thesis prints the last row of A as "... 1 1", a typo: the landmark '
                    'block is the identity')
    except Exception:  # noqa: B902 - only a hint
        pass
    return ''


def _velocity_state(rng):
    return np.array([rng.uniform(-0.3, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-1, 1)]), \
        _spd(rng, 3)


def _velocity_args(rng, hook, state):
    if hook in ('calculate_h', 'calculate_H'):
        return (None,)
    return (rng.uniform(0.01, 0.1), None)


def _integrator_state(rng):
    return np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]), \
        _spd(rng, 3, 0.001)


def _integrator_args(rng, hook, state):
    return (rng.uniform(0.01, 0.1),
            np.array([rng.uniform(0.1, 0.5), rng.uniform(-0.1, 0.1), rng.uniform(-1, 1)]))


def _slam_args(rng, hook, state):
    if hook in ('calculate_h', 'calculate_H'):
        return (1,)
    if hook in ('calculate_g', 'calculate_G_R', 'calculate_G_y'):
        return (np.array([rng.uniform(0.3, 3.0), rng.uniform(-1.5, 1.5)]),)
    return (0.0, np.array([rng.uniform(0.0, 0.3), rng.uniform(-0.05, 0.05),
                           rng.uniform(-0.5, 0.5)]))


_hook_check(VEL, 'TurtlebotVelocityEkf', ('calculate_f', 'calculate_A', 'calculate_B',
                                          'calculate_W', 'calculate_h', 'calculate_H'),
            _velocity_state, _velocity_args)


@_check(VEL, 'prediction + update (one odometry message)')
def _check_velocity_step(ctx):
    rng = ctx.rng('velocity step')
    state = _velocity_state(rng)
    s = _construct(ctx.cls(VEL), VEL, state)
    r = _construct(ctx.reference[VEL], VEL, state)
    t, Q, R = 0.02, np.diag([100.0, 100.0, 100.0]), np.diag([0.0049, 1e-4, 0.0036])
    y = state[0] + np.array([0.07, 0.01, 0.06]) * rng.randn(3)
    for f in (s, r):
        f.prediction(t, None, Q.copy())
        f.update(y.copy(), R.copy())
    _expect('x', s.x, r.x, initial=state[0])
    _expect('P', s.P, r.P, initial=state[1])


_hook_check(INT, 'VelocityIntegrator', ('calculate_f', 'calculate_A', 'calculate_B',
                                        'calculate_W'),
            _integrator_state, _integrator_args)


@_check(INT, 'prediction (five steps from a reset)')
def _check_integrator_steps(ctx):
    rng = ctx.rng('integrator steps')
    s, r = ctx.cls(INT)(), ctx.reference[INT]()
    for k in range(5):
        t = rng.uniform(0.01, 0.1)
        u = np.array([rng.uniform(0.1, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-1.5, 1.5)])
        Q = _spd(rng, 3, 0.01)
        before = copy.deepcopy(r)
        x_before = np.array(s.x, dtype=float)
        s.prediction(t, u.copy(), Q.copy())
        r.prediction(t, u.copy(), Q.copy())
        try:
            _expect('after step %d: x' % (k + 1), s.x, r.x, angles=[2], initial=x_before)
            _expect('after step %d: P' % (k + 1), s.P, r.P)
        except CheckFailure as e:
            raise CheckFailure(str(e) + _jacobians_after_f_hint(s.P, before, t, u, Q))


_hook_check(SLAM, 'TurtlebotEkfSlam', ('calculate_f', 'calculate_A', 'calculate_B',
                                       'calculate_W', 'calculate_h', 'calculate_H',
                                       'calculate_g', 'calculate_G_R', 'calculate_G_y'),
            _slam_state, _slam_args)


def _slam_pair(ctx, rng):
    x, P = _slam_state(rng)
    s = ctx.cls(SLAM)(x.copy(), P.copy())
    r = ctx.reference[SLAM](x.copy(), P.copy())
    s.gate_probability = r.gate_probability = 0.99      # as the pipeline sets it
    return s, r, x, P


@_check(SLAM, 'compatibilityTest accepts z^T Z^-1 z = 8.5 < 9.21 (99 %, 2 dof)')
def _check_slam_accept(ctx):
    rng = ctx.rng('slam accept')
    s, _, _, _ = _slam_pair(ctx, rng)
    Z = _spd(rng, 2, 0.01)
    if not _accepted(s.compatibilityTest(_innovation(rng, Z, 8.5), Z), 'compatibilityTest'):
        raise CheckFailure('rejected an innovation with z^T Z^-1 z = 8.5; the 99 % gate of 2 '
                           'degrees of freedom is M^2 = 9.210')


@_check(SLAM, 'compatibilityTest rejects z^T Z^-1 z = 10 > 9.21 (99 %, 2 dof)')
def _check_slam_reject(ctx):
    rng = ctx.rng('slam reject')
    s, _, _, _ = _slam_pair(ctx, rng)
    Z = _spd(rng, 2, 0.01)
    if _accepted(s.compatibilityTest(_innovation(rng, Z, 10.0), Z), 'compatibilityTest'):
        raise CheckFailure('accepted an innovation with z^T Z^-1 z = 10; the 99 % gate of 2 '
                           'degrees of freedom is M^2 = 9.210')


@_check(SLAM, 'prediction')
def _check_slam_prediction(ctx):
    rng = ctx.rng('slam prediction')
    s, r, x, P = _slam_pair(ctx, rng)
    u = np.array([rng.uniform(0.05, 0.3), rng.uniform(-0.05, 0.05), rng.uniform(-0.5, 0.5)])
    Q = _spd(rng, 3, 0.001)
    before = copy.deepcopy(r)
    s.prediction(0.0, u.copy(), Q.copy())
    r.prediction(0.0, u.copy(), Q.copy())
    _expect('x', s.x, r.x, angles=[2], initial=x)
    try:
        _expect('P', s.P, r.P, initial=P)
    except CheckFailure as e:
        raise CheckFailure(str(e) + _jacobians_after_f_hint(s.P, before, 0.0, u, Q))


@_check(SLAM, 'update (a compatible landmark)')
def _check_slam_update(ctx):
    rng = ctx.rng('slam update')
    s, r, x, P = _slam_pair(ctx, rng)
    R = np.diag([0.02, 0.03]) ** 2
    y = r.calculate_h(1) + 0.02 * rng.randn(2)
    got = s.update(y.copy(), R.copy(), 1)
    r.update(y.copy(), R.copy(), 1)
    _expect('x', s.x, r.x, angles=[2], initial=x)
    _expect('P', s.P, r.P, initial=P)
    if not _accepted(got, 'update'):
        raise CheckFailure('update applied the measurement but returned False')


@_check(SLAM, 'update (an incompatible landmark is rejected, x and P unchanged)')
def _check_slam_update_rejected(ctx):
    rng = ctx.rng('slam update rejected')
    s, r, x, P = _slam_pair(ctx, rng)
    R = np.eye(2) * 1e-4
    y = r.calculate_h(1) + np.array([1.5, -1.5])
    got = s.update(y.copy(), R.copy(), 1)
    _expect('x', s.x, x)
    _expect('P', s.P, P)
    if _accepted(got, 'update'):
        raise CheckFailure('update returned True for a measurement 2 m off (z^T Z^-1 z >> 9.21)')


@_check(SLAM, 'state_augmentation')
def _check_slam_augmentation(ctx):
    rng = ctx.rng('slam augmentation')
    s, r, x, P = _slam_pair(ctx, rng)
    y_ = np.array([rng.uniform(0.5, 3.0), rng.uniform(-1.0, 1.0)])
    R = _spd(rng, 2, 0.001)
    got = s.state_augmentation(y_.copy(), R.copy())
    want = r.state_augmentation(y_.copy(), R.copy())
    _expect('x', s.x, r.x, angles=[2], initial=x)
    _expect('P', s.P, r.P, initial=P)
    if got is None or not isinstance(got, (int, np.integer)) or int(got) != want:
        raise CheckFailure('returned %r, expected the index of the new landmark, %d '
                           '(self.num_landmarks - 1)' % (got, want))
    mask = np.asarray(getattr(s, 'normalize_angle', []), dtype=bool).reshape(-1)
    n = np.asarray(s.x).shape[0]
    if mask.shape[0] != n or mask[3:].any():
        raise CheckFailure('normalize_angle has %d entries for a state of %d: append two False '
                           'entries for the new landmark' % (mask.shape[0], n))


@_check(RUN, 'EKF-SLAM on the simulated run')
def _check_run(ctx):
    opts = ctx.run_options
    data = practice_run(opts['world'], opts['seed'], opts['duration'])
    ref = _reference_run(data)
    deadline = time.time() + opts['timeout']
    try:
        res = run_filters(data, dict((n, ctx.cls(n)) for n in CLASS_NAMES[1:]), deadline=deadline)
    except (CheckFailure, CheckTimeout):
        raise
    except Exception as e:  # noqa: B902 - the student's classes broke the pipeline
        frames = traceback.extract_tb(e.__traceback__)
        where = ('' if frames and frames[-1].filename in ctx.files else
                 '; the pipeline got something it cannot use from your classes: fix the '
                 'failures above first')
        raise CheckFailure('raised ' + _describe_exception(e, ctx.files) + where)
    limit = RUN_ATE_FACTOR * ref['ate'] + RUN_ATE_MARGIN
    got = res['ate']
    summary = ('ATE %.4f m, reference %.4f m (limit %.4f m); %d of %d landmarks mapped, '
               '%d updates (reference %d)' % (got, ref['ate'], limit, len(res['landmarks']),
                                              len(ref['landmarks']), res['counters']['updates'],
                                              ref['counters']['updates']))
    if not got <= limit:     # also catches nan
        raise CheckFailure(summary)
    return summary


# ------------------------------------------------------------------------------------------
# The simulated run (ROS-free)
# ------------------------------------------------------------------------------------------

class PracticeRun(object):
    """A simulated run prepared for the EKF: what the nodes would feed it, without ROS.

    Attributes
    ----------
    world : simulator.World
    run : simulator.SimRun
        The simulator's output (true trajectory, raw detections).
    t : ndarray (N,)
        Odometry stamps, s.
    truth : ndarray (N, 3)
        True pose ``[x, y, yaw]`` at each stamp (``/odom`` of the thesis' experiments).
    odom_twist : ndarray (N, 3)
        Noisy twist ``[vx, vy, w]`` (``/odomNoise``, what the EKF reads).
    odom_pose : ndarray (N, 3)
        The noisy odometry integrated (``/odomNoise``'s pose, from the first true pose).
    frames : list of (float, list of (int, ndarray (2,), ndarray (2, 2)))
        Marker frames (stamp, ``[(id, [x, y] in base_link, covariance)]``) after the
        corrector (bias correction, σ model, camera mount), empty frames left out.
    marker_ids : ndarray (M,), marker_xy : ndarray (M, 2)
        The true map.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def events(self):
        """``('odom', k)`` and ``('markers', j)`` in stamp order (odometry first on ties)."""
        items = [(self.t[k], 0, k, 'odom') for k in range(len(self.t))]
        items += [(f[0], 1, j, 'markers') for j, f in enumerate(self.frames)]
        items.sort()
        return [(kind, i) for _, _, i, kind in items]


def _world_path(world):
    if os.path.isfile(world):
        return world
    candidates = [os.path.join(SOURCE_ROOT, 'config', 'worlds', world + '.yaml')]
    try:
        import rospkg
        candidates.append(os.path.join(rospkg.RosPack().get_path('ar_markers_correction'),
                                       'config', 'worlds', world + '.yaml'))
    except Exception:  # noqa: B902 - no ROS, or the package is not on ROS_PACKAGE_PATH
        pass
    for c in candidates:
        if os.path.isfile(c):
            return os.path.normpath(c)
    raise ValueError('no world %r (a path, or the name of a file in config/worlds/)' % world)


_RUN_CACHE = {}


def practice_run(world=RUN_WORLD, seed=RUN_SEED, duration=RUN_DURATION):
    """Simulate ``world`` and prepare the EKF's input (cached per arguments).

    Parameters
    ----------
    world : str
        A world name of ``config/worlds`` (``'cirs_real'``, ``'gazebo_sim'``) or a path.
    seed : int
        Seed of the simulator (camera noise) and of the odometry noise.
    duration : float or None
        Seconds of the run; None: one lap.

    Returns
    -------
    PracticeRun
    """
    key = (world, int(seed), None if duration is None else float(duration))
    if key in _RUN_CACHE:
        return _RUN_CACHE[key]
    w = load_world(_world_path(world))
    run = simulate(w, seed=int(seed), duration=duration, laps=None if duration else 1)
    corrector = MarkerCorrector(accepted_ids=w.accepted_ids)
    R, tvec = run.camera_T[:3, :3], run.camera_T[:3, 3]
    frames = []
    for stamp, detections in run.frames():
        markers = []
        for m in corrector.process(detections):
            moved, cov = transform_marker(m, R, tvec)
            markers.append((m.id, np.asarray(moved.position[:2]), np.asarray(cov[:2, :2])))
        if markers:
            frames.append((stamp, markers))
    noisy = NoisyOdometry(seed=int(seed))
    twist, pose = [], []
    for k in range(len(run.t)):
        _, step, npose, _ = noisy.process(run.t[k], run.twist[k, 0], run.twist[k, 1],
                                          run.pose[k])
        twist.append([step.v, 0.0, step.w])
        pose.append(npose)
    data = PracticeRun(world=w, run=run, t=np.asarray(run.t, dtype=float),
                       truth=np.asarray(run.pose, dtype=float), odom_twist=np.array(twist),
                       odom_pose=np.array(pose), frames=frames,
                       marker_ids=np.asarray(run.marker_ids),
                       marker_xy=np.asarray(run.marker_xyz)[:, :2],
                       seed=int(seed), duration=duration)
    _RUN_CACHE[key] = data
    return data


def run_filters(data, filter_classes=None, params=None, deadline=None):
    """Run the EKF-SLAM pipeline over a :class:`PracticeRun`.

    Parameters
    ----------
    data : PracticeRun
    filter_classes : dict, optional
        ``{'TurtlebotVelocityEkf': cls, 'VelocityIntegrator': cls, 'TurtlebotEkfSlam': cls}``
        (any subset); default: the package's.
    params : dict, optional
        Overrides of ``ekf_pipeline.DEFAULTS``.
    deadline : float, optional
        ``time.time()`` after which :class:`CheckTimeout` is raised.

    Returns
    -------
    dict
        ``t`` (N,), ``pose`` (N, 3) and ``cov`` (N, 3, 3) after each odometry message,
        ``landmarks`` (OrderedDict id -> (mean (2,), cov (2, 2))), ``counters``, ``ate``
        (RMS position error against the truth, m).
    """
    if filter_classes is not None:      # the pipeline takes the three filters, nothing else
        filter_classes = dict((n, c) for n, c in filter_classes.items() if n in CLASS_NAMES[1:])
    pipe = EkfSlamPipeline(params, filter_classes=filter_classes)
    poses, covs = [], []
    for n, (kind, i) in enumerate(data.events()):
        if deadline is not None and n % 200 == 0 and time.time() > deadline:
            raise CheckTimeout('the run did not finish in its time budget')
        if kind == 'odom':
            pipe.on_odom(float(data.t[i]), data.odom_twist[i], data.odom_pose[i])
            pose, cov = pipe.pose()
            poses.append(np.asarray(pose, dtype=float).reshape(3))
            covs.append(np.asarray(cov, dtype=float).reshape(3, 3))
        else:
            pipe.on_markers(*data.frames[i])
    pose = np.array(poses)
    err = ate(pose, data.truth)['rmse'] if np.all(np.isfinite(pose)) else float('nan')
    return {'t': data.t, 'pose': pose, 'cov': np.array(covs), 'landmarks': pipe.landmarks(),
            'counters': dict(pipe.counters), 'ate': float(err)}


_REFERENCE_RUNS = {}


def _reference_run(data):
    key = id(data)
    if key not in _REFERENCE_RUNS:
        _REFERENCE_RUNS[key] = run_filters(data)
    return _REFERENCE_RUNS[key]


# ------------------------------------------------------------------------------------------
# Grading
# ------------------------------------------------------------------------------------------

class Report(object):
    """The outcome of :func:`grade`: the results, the score, the printed text."""

    def __init__(self, source, results, notes=(), header=''):
        self.source = source
        self.results = list(results)
        self.notes = list(notes)
        self.header = header

    @property
    def passed(self):
        return sum(1 for r in self.results if r.passed)

    @property
    def total(self):
        return len(self.results)

    @property
    def full_marks(self):
        return self.total > 0 and self.passed == self.total

    def failed_names(self):
        """``['Section: name', ...]`` of the failed checks."""
        return ['%s: %s' % (r.section, r.name) for r in self.results if not r.passed]

    def score_line(self):
        return 'Score: %d/%d%s' % (self.passed, self.total,
                                   ' - full marks' if self.full_marks else '')

    def text(self):
        lines = [self.header] if self.header else []
        section = None
        for r in self.results:
            if r.section != section:
                section = r.section
                lines.append('')
                lines.append(section)
            lines.append(format_result(r))
        if self.notes:
            lines.append('')
            lines.append('Notes')
            lines.extend('  - ' + n for n in self.notes)
        lines.append('')
        lines.append(self.score_line())
        return '\n'.join(lines)


def format_result(r):
    """One report line: ``  PASS  name`` / ``  FAIL  name: why``."""
    line = '  %s  %s' % ('PASS' if r.passed else 'FAIL', r.name)
    if r.message:
        line += ': ' + r.message
    return line


def check_names():
    """``[(section, name), ...]`` of every check, in report order."""
    return [(sec, name) for sec, name, _ in _CHECKS]


def grade(student, reference=None, seed=0, run=True, world=RUN_WORLD, run_seed=RUN_SEED,
          duration=RUN_DURATION, timeout=CHECK_TIMEOUT, run_timeout=RUN_TIMEOUT,
          source='<classes>', notes=(), student_files=(), stream=None):
    """Run every check on the student's classes.

    Parameters
    ----------
    student : dict
        ``{name: class}`` (see :func:`load_student`, :func:`classes_from_namespace`).
    reference : dict, optional
        The reference classes; default :func:`reference_classes`.
    seed : int
        Seed of the random inputs of the method checks.
    run : bool
        Include the whole-run check.
    world, run_seed, duration
        The simulated run of that check.
    timeout, run_timeout : float
        Time budgets (s) of a method check and of the run.
    source : str
        What is graded (for the header).
    notes : sequence of str
        Loading notes to print with the report.
    student_files : sequence of str
        File names of the student's code (error messages point into them).
    stream : file, optional
        Print each result there as soon as it is known.

    Returns
    -------
    Report
    """
    reference = reference or reference_classes()
    run_options = {'world': world, 'seed': run_seed, 'duration': duration,
                   'timeout': run_timeout}
    files = set(student_files)
    files.update(c.co_filename for cls in student.values() for c in _code_objects(cls))
    ctx = _Context(student, reference, seed, run_options, files)
    header = 'EKF-SLAM practice: %s\n  checked against ar_markers_correction.filters, ' \
             'seed %d%s' % (source, seed,
                            '; run: %s, seed %d, %s' % (
                                world, run_seed,
                                'one lap' if duration is None else '%g s' % duration)
                            if run else '')
    notes = list(notes) + signature_differences(student, reference)
    if stream is not None:
        print(header, file=stream)
    results = []
    section = None
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for sec, name, func in _CHECKS:
            if sec == RUN and not run:
                continue
            budget = run_timeout + 30.0 if sec == RUN else timeout
            t0 = time.time()
            try:
                note = _in_thread(lambda: func(ctx), budget)
                result = Result(sec, name, True, note or '', time.time() - t0)
            except CheckFailure as e:
                result = Result(sec, name, False, str(e), time.time() - t0)
            except CheckTimeout as e:
                result = Result(sec, name, False, str(e), time.time() - t0)
            except BaseException as e:  # noqa: B902 - the student's exception
                if isinstance(e, KeyboardInterrupt):
                    raise
                result = Result(sec, name, False, 'raised ' + _describe_exception(e, files),
                                time.time() - t0)
            results.append(result)
            if stream is not None:
                if sec != section:
                    section = sec
                    print('\n' + sec, file=stream)
                print(format_result(result), file=stream)
                stream.flush()
    report = Report(source, results, notes, header)
    if stream is not None:
        if notes:
            print('\nNotes', file=stream)
            for n in notes:
                print('  - ' + n, file=stream)
        print('\n' + report.score_line(), file=stream)
    return report


def _code_objects(cls):
    for v in vars(cls).values():
        f = getattr(v, 'fget', v)
        code = getattr(f, '__code__', None)
        if code is not None:
            yield code


def grade_file(path, stream=None, **kw):
    """Load ``path`` (``.py`` or ``.ipynb``) and :func:`grade` it.

    A file that cannot be loaded gives a report with every check failed.
    """
    try:
        classes, notes = load_student(path)
    except StudentLoadError as e:
        results = [Result(sec, name, False, 'not graded: the file did not load', 0.0)
                   for sec, name, _ in _CHECKS if kw.get('run', True) or sec != RUN]
        report = Report(path, results, [str(e)], 'EKF-SLAM practice: %s' % path)
        if stream is not None:
            print(report.header + '\n\nCould not load it: %s\n\n%s'
                  % (e, report.score_line()), file=stream)
        return report
    return grade(classes, source=path, notes=notes, student_files=[path], stream=stream, **kw)


def build_parser():
    ap = argparse.ArgumentParser(
        prog='grade_practice',
        description='Check an EKF-SLAM practice (a .py file or the notebook) against the '
                    'package\'s filters: every method on seeded random inputs, then a whole '
                    'simulated run. Exit status 0 only for full marks.')
    ap.add_argument('file', help='student file: a .py with the classes, or the .ipynb notebook')
    ap.add_argument('--seed', type=int, default=0, help='seed of the random inputs (0)')
    ap.add_argument('--no-run', action='store_true', help='skip the whole-run check')
    ap.add_argument('--world', default=RUN_WORLD, help='world of the run (%s)' % RUN_WORLD)
    ap.add_argument('--run-seed', type=int, default=RUN_SEED,
                    help='seed of the simulated run (%d)' % RUN_SEED)
    ap.add_argument('--duration', type=float, default=RUN_DURATION,
                    help='seconds of the simulated run (%g; 0: one lap)' % RUN_DURATION)
    ap.add_argument('--timeout', type=float, default=CHECK_TIMEOUT,
                    help='time budget of one method check, s (%g)' % CHECK_TIMEOUT)
    ap.add_argument('--run-timeout', type=float, default=RUN_TIMEOUT,
                    help='time budget of the run, s (%g)' % RUN_TIMEOUT)
    ap.add_argument('--export', metavar='OUT.py',
                    help='only write the class cells of the notebook to OUT.py (for '
                         'corrector.launch filter_file:=OUT.py) and exit')
    return ap


def main(argv=None, stream=None):
    """``grade_practice`` command line; returns the exit status."""
    stream = stream or sys.stdout
    args = build_parser().parse_args(argv)
    if args.export:
        if not args.file.endswith('.ipynb'):
            print('grade_practice: --export takes a notebook (.ipynb)', file=sys.stderr)
            return 2
        try:
            n = export_notebook(args.file, args.export)
        except StudentLoadError as e:
            print('grade_practice: %s' % e, file=sys.stderr)
            return 2
        print('%s: %d cells written to %s' % (args.file, n, args.export), file=stream)
        return 0
    if not os.path.isfile(args.file):
        print('grade_practice: no such file: %s' % args.file, file=sys.stderr)
        return 2
    report = grade_file(args.file, stream=stream, seed=args.seed, run=not args.no_run,
                        world=args.world, run_seed=args.run_seed,
                        duration=args.duration or None, timeout=args.timeout,
                        run_timeout=args.run_timeout)
    return 0 if report.full_marks else 1
