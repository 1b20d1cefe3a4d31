"""The thesis' measurement files and calibration tables, read and written.

ROS-free.  :class:`MeasurementRow` is one measurement file; a calibration table (thesis
Figure 9.17) holds rows ``real_x real_z meas_x meas_z`` (m).

Measurement files (thesis Figure 9.15)
--------------------------------------
One file per marker position, named ``<xReal>_<zReal>.csv`` with ``-`` as the
decimal point (``1-2_2.csv`` is x = 1.2 m, z = 2 m). We write a comma-separated
file with one header line and one data row::

    xReal,zReal,x_mean,x_stdev,z_mean,z_stdev
    1.2,2,1.259745,0.002552,2.133567,0.004443

and read that as well as the thesis' own tab-separated layout (two header lines,
``xReal zReal x _ z _`` and ``_ _ mean stdev mean stdev``, then the row).
The thesis only measured the right half (x >= 0), so its names never needed
a minus sign.  Our rule for a name field: an optional leading ``-`` is a
minus sign, then the integer digits, then optionally one ``-`` (or ``.``)
followed by the fractional digits.  So ``-1-2_2`` is (-1.2, 2.0),
``0-5_1`` is (0.5, 1.0) and ``-1_3`` is (-1.0, 3.0).  A field never starts
with its decimal point (the thesis' ``replace('-', '.')`` would read ``-5`` as
``.5``; we read it as -5).  :func:`measurement_name` writes names this way.
"""

import collections
import math
import os
import re

import numpy as np

__all__ = [
    'MeasurementRow', 'as_calibration_table', 'parse_measurement_name', 'measurement_name',
    'write_measurement_file', 'read_measurement_file', 'read_measurement_dir',
    'read_calibration_table', 'write_calibration_table',
]

#: The header line of the measurement files we write (the columns of :class:`MeasurementRow`).
MEASUREMENT_HEADER = ('xReal', 'zReal', 'x_mean', 'x_stdev', 'z_mean', 'z_stdev')
#: One measurement file (thesis Figure 9.15), metres.
MeasurementRow = collections.namedtuple('MeasurementRow', [
    'x_real', 'z_real', 'x_mean', 'x_stdev', 'z_mean', 'z_stdev'])


def as_calibration_table(rows):
    """Rows -> float ndarray (N, 4): real_x, real_z, meas_x, meas_z.

    Accepts MeasurementRow objects / 6-column rows (x_real, z_real, x_mean,
    x_stdev, z_mean, z_stdev) or 4-column rows (real_x, real_z, meas_x, meas_z).
    """
    a = np.asarray([tuple(r) for r in rows], dtype=float)
    if a.ndim != 2 or a.shape[1] not in (4, 6):
        raise ValueError('calibration rows: expected rows of 4 values (real_x real_z '
                         'meas_x meas_z) or 6 values (MeasurementRow), got shape %s'
                         % (a.shape,))
    if a.shape[1] == 6:
        a = a[:, [0, 1, 2, 4]]
    return a


_NAME_FIELD = re.compile(r'^(-?)([0-9]+)(?:[-.]([0-9]+))?$')
_NAME_EXTENSIONS = ('.csv', '.tsv', '.txt')


def parse_measurement_name(name):
    """Real (x, z) of a measurement file from its name (rule in the module docstring).

    Parameters
    ----------
    name : str
        ``<xReal>_<zReal>``, optionally with a directory and a ``.csv``,
        ``.tsv`` or ``.txt`` extension: ``'1-2_2'``, ``'data/-1-2_2.csv'``.

    Returns
    -------
    (float, float)
        ``parse_measurement_name('1-2_2') == (1.2, 2.0)``,
        ``parse_measurement_name('-1-2_2') == (-1.2, 2.0)``.

    Raises
    ------
    ValueError
        If the name does not follow the rule.
    """
    base = os.path.basename(os.fspath(name))
    stem, ext = os.path.splitext(base)
    if ext.lower() not in _NAME_EXTENSIONS:
        stem = base
    fields = stem.split('_')
    if len(fields) != 2:
        raise ValueError('measurement name %r: expected <xReal>_<zReal> with "-" as the '
                         'decimal point, e.g. "1-2_2" or "-1-2_2"' % (name,))
    values = []
    for field in fields:
        m = _NAME_FIELD.match(field)
        if m is None:
            raise ValueError('measurement name %r: field %r is not [-]digits[-digits] '
                             '(e.g. "1-2" = 1.2, "-1-2" = -1.2)' % (name, field))
        sign, whole, frac = m.groups()
        values.append(float('%s%s.%s' % (sign, whole, frac or '0')))
    return values[0], values[1]


def _format_real(v):
    """Decimal text of a real position for file names and rows: 1.2, 2, -0.5."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError('measurement position must be finite, got %r' % v)
    text = ('%.6f' % v).rstrip('0').rstrip('.')
    return '0' if text in ('-0', '') else text


def measurement_name(x_real, z_real):
    """File name stem for a position: ``measurement_name(1.2, 2) == '1-2_2'``.

    Negative values get a leading minus sign (``'-1-2_2'``); at most 6
    decimals (micrometres).  Inverse of :func:`parse_measurement_name`.
    """
    return '_'.join(_format_real(v).replace('.', '-') for v in (x_real, z_real))


def write_measurement_file(path, x_real, z_real, xs, zs):
    """Write one measurement file (thesis Figure 9.15, as CSV: the module docstring) from the
    raw readings.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, written as given (the thesis appends ``.csv`` to
        :func:`measurement_name`).
    x_real, z_real : float
        Where the marker really is (m).
    xs, zs : array_like, shape (N,)
        The N >= 2 readings of x and z (m); the row holds their mean and
        sample standard deviation (``statistics.stdev``, ddof = 1).

    Returns
    -------
    MeasurementRow
        The row written.
    """
    xs = np.asarray(xs, dtype=float).ravel()
    zs = np.asarray(zs, dtype=float).ravel()
    for name, v in (('xs', xs), ('zs', zs)):
        if v.size < 2:
            raise ValueError('write_measurement_file: %s needs at least 2 readings for a '
                             'standard deviation, got %d' % (name, v.size))
        if not np.all(np.isfinite(v)):
            raise ValueError('write_measurement_file: %s contains NaN or inf' % name)
    row = MeasurementRow(float(_format_real(x_real)), float(_format_real(z_real)),
                         float(np.mean(xs)), float(np.std(xs, ddof=1)),
                         float(np.mean(zs)), float(np.std(zs, ddof=1)))
    with open(os.fspath(path), 'w') as f:
        f.write(','.join(MEASUREMENT_HEADER) + '\n')
        f.write(','.join([_format_real(x_real), _format_real(z_real)]
                         + [repr(v) for v in row[2:]]) + '\n')
    return row


def _is_header(tokens):
    return bool(tokens) and tokens[0].lower() in ('xreal', 'mean', 'real_x')


def read_measurement_file(path):
    """Read one measurement file (thesis Figure 9.15).

    Parameters
    ----------
    path : str or os.PathLike
        Comma-, tab- or space-separated file: a header (our one line or the thesis'
        two), then one row ``xReal zReal x_mean x_stdev z_mean z_stdev``.

    Returns
    -------
    MeasurementRow

    Raises
    ------
    ValueError
        Naming the file and line if it holds anything else than the header
        and exactly one row of 6 numbers.
    """
    path = os.fspath(path)
    rows = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            tokens = [t for t in re.split(r'[,\s]+', line) if t]
            if not tokens or _is_header(tokens):
                continue
            if len(tokens) != 6:
                raise ValueError('%s:%d: expected 6 values (xReal zReal x_mean x_stdev z_mean '
                                 'z_stdev), got %d: %r'
                                 % (path, lineno, len(tokens), line.rstrip()))
            try:
                rows.append(MeasurementRow(*[float(t) for t in tokens]))
            except ValueError:
                raise ValueError('%s:%d: not numbers: %r' % (path, lineno, line.rstrip()))
    if len(rows) != 1:
        raise ValueError('%s: expected exactly one measurement row, found %d' % (path, len(rows)))
    return rows[0]


def read_measurement_dir(directory, check_names=True):
    """Read every ``*.csv`` measurement file of a directory (sorted by x_real, z_real).

    Parameters
    ----------
    directory : str or os.PathLike
    check_names : bool, optional
        Check that the (xReal, zReal) of each row agrees with its file name
        (to 1e-9 m).

    Returns
    -------
    list of MeasurementRow
    """
    directory = os.fspath(directory)
    rows = []
    for name in sorted(os.listdir(directory)):
        if not name.lower().endswith('.csv'):
            continue
        path = os.path.join(directory, name)
        row = read_measurement_file(path)
        if check_names:
            xn, zn = parse_measurement_name(name)
            if abs(xn - row.x_real) > 1e-9 or abs(zn - row.z_real) > 1e-9:
                raise ValueError('%s: the row says (%g, %g) but the name says (%g, %g)'
                                 % (path, row.x_real, row.z_real, xn, zn))
        rows.append(row)
    rows.sort(key=lambda r: (r.x_real, r.z_real))
    return rows


def read_calibration_table(path):
    """Read a calibration table (thesis Figure 9.17): rows real_x real_z meas_x meas_z.

    Lines starting with ``#`` and a header line starting with ``real_x`` or
    ``Xreal`` are skipped.

    Returns
    -------
    ndarray, shape (N, 4)
    """
    path = os.fspath(path)
    rows = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            tokens = line.split('#', 1)[0].split()
            if not tokens or _is_header(tokens):
                continue
            try:
                values = [float(t) for t in tokens]
            except ValueError:
                raise ValueError('%s:%d: not numbers: %r' % (path, lineno, line.rstrip()))
            if len(values) != 4:
                raise ValueError('%s:%d: expected 4 values (real_x real_z meas_x meas_z), '
                                 'got %d' % (path, lineno, len(values)))
            rows.append(values)
    return np.array(rows, dtype=float).reshape(-1, 4)


def write_calibration_table(path, rows):
    """Write rows (real_x real_z meas_x meas_z, or MeasurementRows) as a TSV table."""
    a = as_calibration_table(rows)
    with open(os.fspath(path), 'w') as f:
        f.write('real_x\treal_z\tmeas_x\tmeas_z\n')
        for r in a:
            f.write('\t'.join(repr(float(v)) for v in r) + '\n')
