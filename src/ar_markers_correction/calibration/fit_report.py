"""The camera calibration from measurements, with its report (thesis §9.6.3.1 and §9.7).

ROS-free; the command line is :mod:`ar_markers_correction.tools.fit_calibration`.  The thesis
measured a marker at known positions with its measuring script (``measure_marker``), mirrored
the right half of the field of view to the left, and fitted in MATLAB two ``poly23``
correction surfaces (measured (x, z) -> true x, true z) and two ``poly2`` standard-deviation
curves (sigma_x(|x|), sigma_z(|z|)).  This module does the same with the least-squares fitters
of :mod:`ar_markers_correction.calibration.fit`, the file readers of
:mod:`ar_markers_correction.calibration.measurement_files` and
:class:`~ar_markers_correction.core.calibration_model.CalibrationModel`, and adds what a lab
needs to trust the result: the residuals before and after, next to those of the thesis' own
coefficients, and a plot.

Inputs
------
* a directory of measurement files (thesis Figure 9.15, one ``<x>_<z>.csv`` per position,
  as ``measure_marker`` writes them): positions, means and standard deviations;
* or a calibration table (thesis Figure 9.17, ``real_x real_z meas_x meas_z``, e.g.
  ``test/data/fig9_17.tsv``): positions and means only.

``mirror`` adds the left half by negating x (:func:`fit.mirror_right_to_left`), as
the thesis did; the Figure 9.17 table is already mirrored.

The standard-deviation curves come from, in this order: a deviation-data file (the layout of
``test/data/fig9_22.yaml``: ``x: {position: [...], stdev: [...]}``, the same for ``z``), the
stdev columns of the measurement files (sigma_x against |x_real|, sigma_z against z_real,
each file once, before mirroring), or else they are kept from the base model (the thesis').
Three ways to fit them (:data:`DEVIATION_MODES`):

``forced``
    the thesis' way (§9.7.2): a free quadratic fit, then its constant set to 0 so that
    sigma is not negative near 0 (reproduces the thesis' coefficients exactly);
``origin``
    the least-squares optimum with the constant fixed at 0 (better when the data do not
    reach v = 0);
``free``
    all three coefficients as fitted (the model's floor clamps a negative sigma).
"""

import collections
import math
import os

import numpy as np
import yaml

from ar_markers_correction.calibration.fit import (fit_calibration, fit_poly2,
                                                   mirror_right_to_left)
from ar_markers_correction.calibration.measurement_files import (read_calibration_table,
                                                                 read_measurement_dir)
from ar_markers_correction.core.calibration_model import CalibrationModel, poly2, poly23

__all__ = ['DEVIATION_MODES', 'AxisResiduals', 'CalibrationData', 'DeviationData',
           'CalibrationFit', 'load_measurements', 'read_deviation_data', 'deviation_from_rows',
           'fit_deviation', 'residuals', 'fit', 'format_report', 'plot_fit']

DEVIATION_MODES = ('forced', 'origin', 'free')

#: RMS and largest absolute error of one axis (m).
AxisResiduals = collections.namedtuple('AxisResiduals', ['rms', 'max'])


class CalibrationData(object):
    """Calibration measurements, the rows the surfaces are fitted to.

    Attributes
    ----------
    table : ndarray, shape (N, 4)
        real_x, real_z, meas_x, meas_z (m), after mirroring when asked.
    rows : list of MeasurementRow or None
        The measurement files as read (before mirroring); None for a table.
    source : str
    mirrored : bool
    """

    def __init__(self, table, rows=None, source='', mirrored=False):
        self.table = np.asarray(table, dtype=float).reshape(-1, 4)
        self.rows = rows
        self.source = source
        self.mirrored = mirrored

    def __len__(self):
        return len(self.table)


class DeviationData(object):
    """Standard-deviation samples of both axes: ``(position, stdev)`` arrays (m)."""

    def __init__(self, x, z, source=''):
        self.x = tuple(np.asarray(a, dtype=float).ravel() for a in x)
        self.z = tuple(np.asarray(a, dtype=float).ravel() for a in z)
        self.source = source
        for axis, (v, s) in (('x', self.x), ('z', self.z)):
            if v.shape != s.shape:
                raise ValueError('%s: deviation data %s has %d positions but %d stdevs'
                                 % (source, axis, v.size, s.size))
            if v.size < 3:
                raise ValueError('%s: deviation data %s needs at least 3 points for a '
                                 'quadratic, got %d' % (source, axis, v.size))


def load_measurements(directory=None, table=None, mirror=False):
    """Read the calibration measurements (exactly one of ``directory`` and ``table``).

    Parameters
    ----------
    directory : str, optional
        Directory of measurement files ``<x>_<z>.csv`` (thesis Figure 9.15).
    table : str, optional
        Calibration table ``real_x real_z meas_x meas_z`` (thesis Figure 9.17).
    mirror : bool
        Add the left half by mirroring the right half (the rows must all have x_real >= 0).

    Returns
    -------
    CalibrationData

    Raises
    ------
    ValueError
        Naming the input: nothing or both given, no rows, or rows with x_real < 0 to mirror.
    """
    if (directory is None) == (table is None):
        raise ValueError('give either a directory of measurement files or a table')
    if directory is not None:
        if not os.path.isdir(directory):
            raise ValueError('%s: not a directory' % directory)
        rows = read_measurement_dir(directory)
        if not rows:
            raise ValueError('%s: no measurement files (*.csv) in it' % directory)
        a = np.array([[r.x_real, r.z_real, r.x_mean, r.z_mean] for r in rows], dtype=float)
        source = directory
    else:
        rows = None
        a = read_calibration_table(table)
        if len(a) == 0:
            raise ValueError('%s: no rows' % table)
        source = table
    if mirror:
        if np.any(a[:, 0] < 0):
            raise ValueError('%s: --mirror adds the left half from the right half, but %d '
                             'row(s) already have x_real < 0 (the Figure 9.17 table is '
                             'already mirrored): drop --mirror'
                             % (source, int(np.sum(a[:, 0] < 0))))
        a = mirror_right_to_left(a)
    return CalibrationData(a, rows, source, mirror)


def read_deviation_data(path):
    """Read standard-deviation samples in the layout of ``test/data/fig9_22.yaml``.

    ``x: {position: [...], stdev: [...]}`` and the same for ``z`` (m); other keys are
    ignored.

    Returns
    -------
    DeviationData
    """
    with open(path) as f:
        try:
            d = yaml.safe_load(f)
        except yaml.YAMLError as e:
            raise ValueError('%s: not valid YAML: %s' % (path, e))
    out = {}
    for axis in ('x', 'z'):
        try:
            entry = d[axis]
            out[axis] = ([float(v) for v in entry['position']],
                         [float(v) for v in entry['stdev']])
        except (KeyError, TypeError, ValueError):
            raise ValueError('%s: expected %s: {position: [m, ...], stdev: [m, ...]}'
                             % (path, axis))
    return DeviationData(out['x'], out['z'], source=path)


def deviation_from_rows(rows, source=''):
    """Standard-deviation samples from measurement files: (|x_real|, x_stdev), (z_real, z_stdev)."""
    a = np.array([tuple(r) for r in rows], dtype=float).reshape(-1, 6)
    return DeviationData((np.abs(a[:, 0]), a[:, 3]), (a[:, 1], a[:, 5]),
                         source='%s (stdev columns)' % source)


def fit_deviation(v, sigma, mode='forced'):
    """Fit ``sigma ~ poly2(p, v)`` in one of :data:`DEVIATION_MODES` (module docstring)."""
    if mode not in DEVIATION_MODES:
        raise ValueError('deviation fit %r: expected one of %s'
                         % (mode, ', '.join(DEVIATION_MODES)))
    return fit_poly2(v, sigma, force_zero_constant=(mode == 'forced'),
                     through_origin=(mode == 'origin'))


def residuals(model, table):
    """Errors of ``model`` on calibration rows, per axis.

    Parameters
    ----------
    model : CalibrationModel or None
        None: the raw measurement (no correction).
    table : ndarray, shape (N, 4)

    Returns
    -------
    dict
        ``{'x': AxisResiduals, 'z': AxisResiduals}`` (m).
    """
    rx, rz, mx, mz = np.asarray(table, dtype=float).T
    if model is None:
        cx, cz = mx, mz
    else:
        cx, _, cz = model.correct(mx, np.zeros_like(mx), mz)
    out = {}
    for axis, e in (('x', cx - rx), ('z', cz - rz)):
        out[axis] = AxisResiduals(float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e))))
    return out


class CalibrationFit(object):
    """The result of :func:`fit`.

    Attributes
    ----------
    model : CalibrationModel
    data : CalibrationData
    deviation : DeviationData or None
        The samples the sigma curves were fitted to (None: kept from the base model).
    deviation_mode : str
    base : CalibrationModel
    reference : CalibrationModel
        The model compared with (the thesis').
    raw, fitted, reference_residuals : dict
        :func:`residuals` of no correction, of ``model`` and of ``reference``.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)


def fit(data, deviation=None, deviation_mode='forced', base=None, reference=None):
    """Fit the correction surfaces (and the sigma curves when there are samples).

    Parameters
    ----------
    data : CalibrationData
    deviation : DeviationData, optional
        Samples for the sigma curves; None uses the stdev columns of ``data.rows`` when there
        are some, else keeps the base model's curves.
    deviation_mode : str
        See :data:`DEVIATION_MODES`.
    base : CalibrationModel, optional
        Where the sigma curves (when not fitted), sigma_y and sigma_floor come from (default
        the thesis' model).
    reference : CalibrationModel, optional
        The model the residuals are compared with (default the thesis' model).

    Returns
    -------
    CalibrationFit
    """
    base = CalibrationModel.thesis_default() if base is None else base
    reference = CalibrationModel.thesis_default() if reference is None else reference
    if deviation is None and data.rows is not None:
        deviation = deviation_from_rows(data.rows, data.source)
    if deviation is not None:
        px_dev = fit_deviation(deviation.x[0], deviation.x[1], deviation_mode)
        pz_dev = fit_deviation(deviation.z[0], deviation.z[1], deviation_mode)
    else:
        px_dev, pz_dev = base.polyX_dev, base.polyZ_dev
    dev_base = CalibrationModel(base.polyX, base.polyZ, px_dev, pz_dev, base.sigma_y,
                                base.sigma_floor)
    surfaces, _ = fit_calibration(data.table, base=dev_base)
    fitted = residuals(surfaces, data.table)
    description = (
        'fit_calibration: poly23 least squares on %d rows of %s%s (RMS x %.4f m, z %.4f m; '
        'raw %.4f m, %.4f m); sigma curves: %s.'
        % (len(data), os.path.basename(os.path.normpath(data.source)) or data.source,
           ', mirrored' if data.mirrored else '', fitted['x'].rms, fitted['z'].rms,
           residuals(None, data.table)['x'].rms, residuals(None, data.table)['z'].rms,
           '%s poly2 fit of %s' % (deviation_mode, os.path.basename(deviation.source))
           if deviation is not None else 'kept from the base model'))
    model = CalibrationModel(surfaces.polyX, surfaces.polyZ, px_dev, pz_dev, base.sigma_y,
                             base.sigma_floor, description=description)
    return CalibrationFit(model=model, data=data, deviation=deviation,
                          deviation_mode=deviation_mode, base=base, reference=reference,
                          raw=residuals(None, data.table), fitted=fitted,
                          reference_residuals=residuals(reference, data.table))


def _fmt_coeffs(p):
    return '[' + ', '.join('%.6g' % v for v in p) + ']'


def _negative_past(p):
    """Smallest v > 0 where poly2(p, v) turns negative, or None."""
    roots = np.roots([p[0], p[1], p[2]]) if p[0] != 0 else (
        np.array([-p[2] / p[1]]) if p[1] != 0 else np.array([]))
    pos = sorted(float(r.real) for r in np.atleast_1d(roots)
                 if abs(r.imag) < 1e-12 and r.real > 1e-9)
    for r in pos:
        if poly2(p, r + 1e-6) < 0:
            return r
    return None


def format_report(result):
    """The text ``fit_calibration`` prints: residuals, coefficients, sigma curves."""
    d = result.data
    lines = ['fit_calibration: %d rows from %s%s' % (
        len(d), d.source, ' (right half mirrored to the left)' if d.mirrored else '')]
    lines.append('bias correction (poly23, measured (x, z) -> true), residuals in m:')
    lines.append('  %-24s %9s %9s   %9s %9s' % ('', 'x RMS', 'x max', 'z RMS', 'z max'))
    for label, r in (('raw measurement', result.raw),
                     ('reference (thesis)', result.reference_residuals),
                     ('this fit', result.fitted)):
        lines.append('  %-24s %9.4f %9.4f   %9.4f %9.4f'
                     % (label, r['x'].rms, r['x'].max, r['z'].rms, r['z'].max))
    m = result.model
    lines.append('  polyX = %s' % _fmt_coeffs(m.polyX))
    lines.append('  polyZ = %s' % _fmt_coeffs(m.polyZ))
    if result.deviation is None:
        lines.append('standard deviation (poly2): no samples, curves kept from the base model')
    else:
        lines.append('standard deviation (poly2, sigma = p0 v^2 + p1 v + p2), %s fit of %s:'
                     % (result.deviation_mode, result.deviation.source))
    for axis, p, ref, samples in (('x', m.polyX_dev, result.reference.polyX_dev,
                                   result.deviation.x if result.deviation else None),
                                  ('z', m.polyZ_dev, result.reference.polyZ_dev,
                                   result.deviation.z if result.deviation else None)):
        text = '  sigma_%s = %s   (reference %s)' % (axis, _fmt_coeffs(p), _fmt_coeffs(ref))
        if samples is not None:
            e = poly2(p, samples[0]) - samples[1]
            text += '; %d points, RMS %.2g m' % (samples[0].size, float(np.sqrt(np.mean(e ** 2))))
        lines.append(text)
        neg = _negative_past(p)
        if neg is not None:
            lines.append('    sigma_%s < 0 past |%s| = %.2f m: clamped at sigma_floor = %g m'
                         % (axis, axis, neg, m.sigma_floor))
    return '\n'.join(lines)


def _plot_surfaces(fig, result):
    """Panels 1 and 2: the x and z correction surfaces with the calibration points."""
    rx, rz, mx, mz = result.data.table.T
    m = result.model
    # the correction surfaces, inside the wedge of the measured field of view
    half = math.atan2(float(np.max(np.abs(mx))), float(mz[np.argmax(np.abs(mx))]))
    gx, gz = np.meshgrid(np.linspace(mx.min(), mx.max(), 41),
                         np.linspace(max(0.0, mz.min() - 0.2), mz.max() + 0.1, 41))
    outside = np.abs(gx) > gz * math.tan(half * 1.05) + 0.1
    for k, (p, truth, name) in enumerate(((m.polyX, rx, 'x'), (m.polyZ, rz, 'z'))):
        ax = fig.add_subplot(2, 3, k + 1, projection='3d')
        s = np.where(outside, np.nan, poly23(p, gx, gz))
        ax.plot_surface(gx, gz, s, cmap='viridis', alpha=0.6, linewidth=0)
        ax.scatter(mx, mz, truth, color='r', s=14, label='calibration points')
        ax.set_xlabel('measured x (m)')
        ax.set_ylabel('measured z (m)')
        ax.set_zlabel('true %s (m)' % name)
        ax.set_title('poly23 correction of %s' % name)
        ax.legend(loc='upper left', fontsize='small')


def _plot_residual_map(ax, result):
    """Panel 3: true, raw and corrected positions in the optical frame."""
    rx, rz, mx, mz = result.data.table.T
    cx, _, cz = result.model.correct(mx, np.zeros_like(mx), mz)
    ax.plot(rx, rz, 'ko', mfc='none', label='true')
    ax.plot(mx, mz, 'rx', label='measured (RMS %.3f / %.3f m)'
            % (result.raw['x'].rms, result.raw['z'].rms))
    ax.plot(cx, cz, 'b+', label='corrected (RMS %.3f / %.3f m)'
            % (result.fitted['x'].rms, result.fitted['z'].rms))
    for i in range(len(rx)):
        ax.plot([rx[i], mx[i]], [rz[i], mz[i]], 'r-', lw=0.5)
    ax.set_xlabel('x (m, right)')
    ax.set_ylabel('z (m, forward)')
    ax.set_title('residuals in the optical frame')
    ax.set_ylim(min(0.0, float(rz.min()) - 0.2), float(max(rz.max(), mz.max())) + 1.0)
    ax.legend(fontsize='small', loc='upper center', ncol=2)


def _plot_deviation(ax, result, axis):
    """Panel 4 (``axis`` 'x') or 5 ('z'): the fitted and reference sigma curves, samples."""
    m = result.model
    p = m.polyX_dev if axis == 'x' else m.polyZ_dev
    ref = result.reference.polyX_dev if axis == 'x' else result.reference.polyZ_dev
    samples = getattr(result.deviation, axis) if result.deviation else None
    rx, rz = result.data.table.T[:2]
    vmax = max(float(np.max(samples[0])) if samples is not None else 0.0,
               float(np.max(np.abs(rx if axis == 'x' else rz))))
    v = np.linspace(0.0, vmax * 1.1, 200)
    ax.plot(v, poly2(p, v), 'b-', label='fit %s' % _fmt_coeffs(p))
    ax.plot(v, poly2(ref, v), 'g--', label='reference %s' % _fmt_coeffs(ref))
    ax.plot(v, np.maximum(poly2(p, v), m.sigma_floor), 'b:', lw=0.8,
            label='used (floor %g m)' % m.sigma_floor)
    if samples is not None:
        ax.plot(samples[0], samples[1], 'ro', label='samples')
    ax.set_xlabel('|%s| (m)' % axis)
    ax.set_ylabel('sigma_%s (m)' % axis)
    ax.set_title('poly2 standard deviation of %s' % axis)
    ax.legend(fontsize='small')
    ax.grid(True, alpha=0.3)


def _plot_rms_bars(ax, result):
    """Panel 6: the RMS residuals of the raw measurement, the reference and the fit."""
    labels = ['raw', 'reference', 'this fit']
    res = [result.raw, result.reference_residuals, result.fitted]
    pos = np.arange(len(labels))
    ax.bar(pos - 0.2, [r['x'].rms for r in res], 0.4, label='x')
    ax.bar(pos + 0.2, [r['z'].rms for r in res], 0.4, label='z')
    ax.set_xticks(pos)
    ax.set_xticklabels(labels)
    ax.set_ylabel('RMS error (m)')
    ax.set_title('residual RMS on the calibration rows')
    ax.legend()


def plot_fit(result, path):
    """Plot the fitted surfaces and sigma curves with their data to ``path`` (PNG).

    Six panels: the x and z correction surfaces over the measured (x, z) with the
    calibration points, the residual map (true, raw and corrected positions), the two sigma
    curves with their samples, and the RMS residuals as bars.  Needs matplotlib (Agg).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers '3d' on old matplotlib)

    fig = plt.figure(figsize=(16, 9.5))
    fig.suptitle('Camera calibration: %d rows of %s'
                 % (len(result.data.table), result.data.source))
    _plot_surfaces(fig, result)
    _plot_residual_map(fig.add_subplot(2, 3, 3), result)
    _plot_deviation(fig.add_subplot(2, 3, 4), result, 'x')
    _plot_deviation(fig.add_subplot(2, 3, 5), result, 'z')
    _plot_rms_bars(fig.add_subplot(2, 3, 6), result)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=80)
    plt.close(fig)
