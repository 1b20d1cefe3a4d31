"""The practice notebook and the skeletons the grader reads
(ar_markers_correction.evaluation.grader.load, tools.grade_practice --export).

* the notebook is valid, every code cell compiles, its graded cells are the class cells;
* the exported notebook is a filter file;
* the notebook's skeleton cells and the template have the reference's class and method
  signatures, and hold the same code.
"""
import ast
import inspect
import io
import os

import pytest

from ar_markers_correction.evaluation.grader.load import (
    CLASS_NAMES, PRACTICE_METHODS, load_student, notebook_cells, reference_classes,
    signature_differences)
from ar_markers_correction.evaluation.grader.report import grade
from ar_markers_correction.tools.grade_practice import main as grade_practice_main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TEMPLATE = os.path.join(ROOT, 'practice', 'student_template.py')
NOTEBOOK = os.path.join(ROOT, 'practice', 'ekf_slam_practice.ipynb')


def notebook():
    nbformat = pytest.importorskip('nbformat')
    return nbformat, nbformat.read(NOTEBOOK, as_version=4)


def test_notebook_is_valid_and_every_code_cell_compiles():
    nbformat, nb = notebook()
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == 'code']
    assert len(code) >= 8
    for i, cell in enumerate(code):
        assert cell.outputs == [] and cell.execution_count is None, 'cell %d has outputs' % i
        compile(cell.source, 'notebook code cell %d' % i, 'exec')
    text = '\n'.join(c.source for c in nb.cells if c.cell_type == 'markdown')
    for needle in ('Joseph', 'chi^2', 'G_R', 'G_y', 'P_{LL}', 'P_{LR}', 'filter_file'):
        assert needle in text, needle


def test_notebook_grader_cells_are_the_class_cells_only():
    _, nb = notebook()
    cells = notebook_cells(NOTEBOOK)
    sources = [s for _, s in cells]
    defined = set()
    for s in sources:
        tree = ast.parse(s)
        defined.update(n.name for n in tree.body if isinstance(n, ast.ClassDef))
        assert 'run_filters' not in s and 'plt.' not in s
    assert defined == set(CLASS_NAMES)
    classes, notes = load_student(NOTEBOOK)
    assert not notes and list(classes) == list(CLASS_NAMES)
    report = grade(classes, run=False)
    assert report.passed == 0


def test_notebook_export_gives_a_filter_file(tmp_path):
    out = str(tmp_path / 'mine.py')
    stream = io.StringIO()
    rc = grade_practice_main(['--export', out, NOTEBOOK], stream=stream)
    text = stream.getvalue()
    assert rc == 0 and 'written' in text
    classes, notes = load_student(out)
    assert not notes and list(classes) == list(CLASS_NAMES)


def skeleton_classes():
    """(label, {name: class}) of the template and of the notebook's skeleton cells."""
    tmpl, _ = load_student(TEMPLATE)
    out = [('student_template.py', tmpl)]
    if os.path.exists(NOTEBOOK):
        try:
            import nbformat  # noqa: F401
            nbc, _ = load_student(NOTEBOOK)
            out.append(('ekf_slam_practice.ipynb', nbc))
        except ImportError:
            pass
    return out


def test_skeletons_have_the_reference_signatures():
    ref = reference_classes()
    for label, classes in skeleton_classes():
        assert list(classes) == list(CLASS_NAMES), label
        assert signature_differences(classes) == [], label
        for cname, cls in classes.items():
            # the practice's methods, each with the reference's exact signature
            for m in PRACTICE_METHODS[cname]:
                assert inspect.signature(getattr(cls, m)) == \
                    inspect.signature(getattr(ref[cname], m)), (label, cname, m)
            # and nothing public the reference does not have
            for m, v in vars(cls).items():
                if m.startswith('_') and m != '__init__':
                    continue
                assert hasattr(ref[cname], m), (label, cname, m)
                if inspect.isfunction(v):
                    assert inspect.signature(v) == inspect.signature(getattr(ref[cname], m)), \
                        (label, cname, m)
            # the same class hierarchy
            if cname != 'ExtendedKalmanFilter':
                assert issubclass(cls, classes['ExtendedKalmanFilter']), (label, cname)


def test_template_and_notebook_hold_the_same_skeleton():
    if len(skeleton_classes()) < 2:
        pytest.skip('nbformat missing')
    with open(TEMPLATE) as f:
        template = f.read()
    for _, source in notebook_cells(NOTEBOOK):
        assert source.strip() in template, source[:80]
