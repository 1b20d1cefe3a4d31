"""Grading: run every check on the student's classes, and the report (score, printed text)."""
import collections
import time
import warnings

from ar_markers_correction.evaluation.grader.checks import CHECKS, RUN, Context
from ar_markers_correction.evaluation.grader.compare import CheckFailure
from ar_markers_correction.evaluation.grader.load import (
    CheckTimeout, StudentLoadError, describe_exception, in_thread, load_student,
    reference_classes, signature_differences)
from ar_markers_correction.evaluation.grader.simulated_run import (
    RUN_DURATION, RUN_SEED, RUN_WORLD)

#: Time budgets (s) of one method check and of the whole run.
CHECK_TIMEOUT = 10.0
RUN_TIMEOUT = 300.0

#: One line of the report: ``section`` (class), ``name`` (method / what), ``passed``,
#: ``message`` (why it failed, or a note), ``seconds``.
Result = collections.namedtuple('Result', ['section', 'name', 'passed', 'message', 'seconds'])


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
    ctx = Context(student, reference, seed, run_options, files)
    header = _header(source, seed, (world, run_seed, duration) if run else None)
    notes = list(notes) + signature_differences(student, reference)
    if stream is not None:
        print(header, file=stream)
    results = _run_checks(ctx, run, timeout, run_timeout, stream)
    report = Report(source, results, notes, header)
    if stream is not None:
        if notes:
            print('\nNotes', file=stream)
            for n in notes:
                print('  - ' + n, file=stream)
        print('\n' + report.score_line(), file=stream)
    return report


def _header(source, seed, run):
    """The report's first lines; ``run``: ``(world, seed, duration)`` of the whole-run check,
    or None without it."""
    if run is None:
        what = ''
    else:
        world, run_seed, duration = run
        what = '; run: %s, seed %d, %s' % (world, run_seed, 'one lap' if duration is None
                                           else '%g s' % duration)
    return 'EKF-SLAM practice: %s\n  checked against ar_markers_correction.filters, ' \
        'seed %d%s' % (source, seed, what)


def _run_checks(ctx, run, timeout, run_timeout, stream=None):
    """The :class:`Result` of every check (the whole run only with ``run``), in report order;
    each printed to ``stream`` as soon as it is known."""
    results = []
    section = None
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for sec, name, func in CHECKS:
            if sec == RUN and not run:
                continue
            budget = run_timeout + 30.0 if sec == RUN else timeout
            result = _run_check(ctx, sec, name, func, budget)
            results.append(result)
            if stream is not None:
                if sec != section:
                    section = sec
                    print('\n' + sec, file=stream)
                print(format_result(result), file=stream)
                stream.flush()
    return results


def _run_check(ctx, sec, name, func, budget):
    """Run one check in a worker thread with ``budget`` s; its :class:`Result`."""
    t0 = time.time()
    try:
        note = in_thread(lambda: func(ctx), budget)
        return Result(sec, name, True, note or '', time.time() - t0)
    except CheckFailure as e:
        return Result(sec, name, False, str(e), time.time() - t0)
    except CheckTimeout as e:
        return Result(sec, name, False, str(e), time.time() - t0)
    except BaseException as e:  # noqa: B902 - the student's exception
        if isinstance(e, KeyboardInterrupt):
            raise
        return Result(sec, name, False, 'raised ' + describe_exception(e, ctx.files),
                      time.time() - t0)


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
                   for sec, name, _ in CHECKS if kw.get('run', True) or sec != RUN]
        report = Report(path, results, [str(e)], 'EKF-SLAM practice: %s' % path)
        if stream is not None:
            print(report.header + '\n\nCould not load it: %s\n\n%s'
                  % (e, report.score_line()), file=stream)
        return report
    return grade(classes, source=path, notes=notes, student_files=[path], stream=stream, **kw)
