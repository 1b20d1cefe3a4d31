"""The practice's classes, and loading the student's from a ``.py`` file or a notebook.

Which cells of a notebook are the student's classes: the code cells tagged ``practice``
(the practice notebook tags its skeleton cells so); in a notebook without that tag, every
code cell that defines a class, plus the cells that only import.  Cells tagged
``skip-grading`` never run.  IPython magics (``%...``, ``!...``) are skipped.

The student's code runs in a worker thread with a time budget (:func:`in_thread`), so an
endless loop costs a failure, not the session.
"""
import ast
import collections
import importlib.util
import inspect
import os
import threading
import traceback

import numpy as np

from ar_markers_correction import filters as _reference_filters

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

NOTEBOOK_TAG = 'practice'
SKIP_TAG = 'skip-grading'


class StudentLoadError(Exception):
    """The student's file could not be read or imported (the message says why)."""


class CheckTimeout(Exception):
    """A check ran out of its time budget."""


def reference_classes():
    """``{name: class}`` of the package's filters (the reference implementation)."""
    return collections.OrderedDict((n, getattr(_reference_filters, n)) for n in CLASS_NAMES)


def classes_from_namespace(namespace):
    """The practice classes found in a namespace (a module's ``vars()``, ``globals()``)."""
    return collections.OrderedDict((n, namespace[n]) for n in CLASS_NAMES
                                   if isinstance(namespace.get(n), type))


def _short_path(path):
    """``path`` relative to the working directory when that is shorter."""
    if path.startswith('<') or not os.path.isabs(path):
        return path
    rel = os.path.relpath(path)
    return rel if len(rel) < len(path) else os.path.normpath(path)


def describe_exception(exc, files=None):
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


def in_thread(func, timeout):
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
                               % (path, describe_exception(e, {path})))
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
            notes.append('cell %d did not run: %s' % (index, describe_exception(e, {filename})))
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
        namespace, notes = in_thread(lambda: loader(path), timeout)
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
