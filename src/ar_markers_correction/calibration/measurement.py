"""Collect N readings of one marker at a known position (thesis §13.1), ROS-free.

The thesis' measuring script subscribes to ``/ar_detector/ar_markers``, keeps the
x and z of marker 16 until it has 100 readings, and writes one measurement file
(Figure 9.15; we write it as CSV with the header ``xReal,zReal,x_mean,x_stdev,z_mean,z_stdev``,
:mod:`measurement_files`) named after the true
position (``1-2_2.csv`` for x = 1.2 m, z = 2 m).  This module is that script's
logic without ROS: :class:`MarkerCollector` filters and counts the readings,
:meth:`MarkerCollector.statistics` summarises them and
:meth:`MarkerCollector.write` writes the file with
:func:`ar_markers_correction.calibration.measurement_files.write_measurement_file`.
``measure_node`` feeds it from the live topic or from a bag.

Differences from the thesis' script (its listing, §13.1):

* it looked at ``markers[0]`` only, so a frame where another marker came first
  was lost; the collector looks through the whole array and takes the first
  marker with the wanted id (a second one in the same frame is counted in
  ``duplicates`` and ignored: one reading per image);
* a reading with a NaN or infinite coordinate is counted and skipped;
* the true position comes from the file name as in the thesis, or is given as
  numbers (then the name is :func:`measurement_files.measurement_name`); a negative x
  is written with a leading minus sign (the thesis only measured x >= 0).

Readings are in the camera optical frame of the detector (x right, y down,
z forward, metres).
"""

import collections
import math
import os

import numpy as np

from ar_markers_correction.calibration.measurement_files import (measurement_name,
                                                                 parse_measurement_name,
                                                                 write_measurement_file)

__all__ = ['MarkerCollector', 'ReadingStatistics', 'measurement_target',
           'append_table_row', 'DEFAULT_MARKER_ID', 'DEFAULT_COUNT']

#: The id the thesis' script measured (its listing tests ``id == 16``).
DEFAULT_MARKER_ID = 16
#: Readings per position (thesis §9.6.3.1 and §9.7.1).
DEFAULT_COUNT = 100

#: Summary of the collected readings (metres; stdev is the sample one, ddof = 1).
ReadingStatistics = collections.namedtuple('ReadingStatistics', [
    'n', 'x_mean', 'x_stdev', 'y_mean', 'y_stdev', 'z_mean', 'z_stdev'])


class MarkerCollector(object):
    """Keep the readings of one marker id until ``count`` of them are in.

    Parameters
    ----------
    marker_id : int
        ArUco id to keep (default 16, the thesis').
    count : int
        Number of readings wanted (>= 2, for a standard deviation).

    Attributes
    ----------
    received : int
        Markers looked at (of any id), excluding those offered after :attr:`done`.
    other_ids : int
        Markers with another id.
    duplicates : int
        Extra markers with the wanted id in one frame (ignored).
    non_finite : int
        Readings of the wanted id with a NaN / infinite coordinate (ignored).
    """

    def __init__(self, marker_id=DEFAULT_MARKER_ID, count=DEFAULT_COUNT):
        if isinstance(marker_id, bool) or int(marker_id) != marker_id:
            raise ValueError('marker id: expected an integer, got %r' % (marker_id,))
        if isinstance(count, bool) or int(count) != count or count < 2:
            raise ValueError('reading count: expected an integer >= 2 (a standard deviation '
                             'needs two readings), got %r' % (count,))
        self.marker_id = int(marker_id)
        self.count = int(count)
        self._xyz = []
        self._stamps = []
        self.received = 0
        self.other_ids = 0
        self.duplicates = 0
        self.non_finite = 0

    # -- feeding -------------------------------------------------------------
    @property
    def n(self):
        """Readings kept so far."""
        return len(self._xyz)

    @property
    def done(self):
        """True once :attr:`count` readings are in."""
        return self.n >= self.count

    @property
    def fraction(self):
        """Progress in [0, 1]."""
        return min(1.0, self.n / float(self.count))

    def add(self, marker_id, x, y, z, stamp=None):
        """Offer one detection; return True if it was kept.

        Parameters
        ----------
        marker_id : int
        x, y, z : float
            Position in the camera optical frame (m).
        stamp : float, optional
            Time of the image (s); kept with the reading.
        """
        if self.done:
            return False
        self.received += 1
        if int(marker_id) != self.marker_id:
            self.other_ids += 1
            return False
        xyz = (float(x), float(y), float(z))
        if not all(math.isfinite(v) for v in xyz):
            self.non_finite += 1
            return False
        self._xyz.append(xyz)
        self._stamps.append(None if stamp is None else float(stamp))
        return True

    def add_frame(self, detections, stamp=None):
        """Offer one frame (one MarkerArray): keep at most one reading of the id.

        Parameters
        ----------
        detections : iterable
            ``visualization_msgs/Marker``-like objects (``.id``,
            ``.pose.position.x/y/z``) or tuples ``(id, x, y, z)``.
        stamp : float, optional
            Time of the frame (s); by default each marker's ``header.stamp``
            when it has one.

        Returns
        -------
        bool
            True if a reading was kept from this frame.
        """
        kept = False
        for d in detections:
            mid, x, y, z, t = _unpack(d)
            if kept and int(mid) == self.marker_id and not self.done:
                self.received += 1
                self.duplicates += 1
                continue
            if self.add(mid, x, y, z, stamp if stamp is not None else t):
                kept = True
        return kept

    # -- results -------------------------------------------------------------
    @property
    def readings(self):
        """ndarray, shape (n, 3): the kept x, y, z (m)."""
        return np.array(self._xyz, dtype=float).reshape(-1, 3)

    @property
    def stamps(self):
        """list of float or None: the stamp of each kept reading."""
        return list(self._stamps)

    def statistics(self):
        """Mean and sample standard deviation of x, y, z.

        Returns
        -------
        ReadingStatistics

        Raises
        ------
        ValueError
            With fewer than two readings.
        """
        if self.n < 2:
            raise ValueError('marker %d: %d reading(s), a standard deviation needs at least 2'
                             % (self.marker_id, self.n))
        a = self.readings
        m = a.mean(axis=0)
        s = a.std(axis=0, ddof=1)
        return ReadingStatistics(self.n, float(m[0]), float(s[0]), float(m[1]), float(s[1]),
                                 float(m[2]), float(s[2]))

    def summary(self):
        """One line: counts of what was kept and what was not."""
        return ('marker %d: %d/%d readings kept; %d markers seen, %d of other ids, '
                '%d duplicates in a frame, %d not finite'
                % (self.marker_id, self.n, self.count, self.received, self.other_ids,
                   self.duplicates, self.non_finite))

    def write(self, path, x_real, z_real):
        """Write the thesis' measurement file (Figure 9.15) of the kept readings.

        Returns
        -------
        measurement_files.MeasurementRow
        """
        if self.n < 2:
            raise ValueError('marker %d: %d reading(s), nothing to write (need >= 2)'
                             % (self.marker_id, self.n))
        a = self.readings
        return write_measurement_file(path, x_real, z_real, a[:, 0], a[:, 2])


def _unpack(d):
    """(id, x, y, z, stamp) of a Marker message or an (id, x, y, z) tuple."""
    if hasattr(d, 'pose'):
        p = d.pose.position
        stamp = None
        header = getattr(d, 'header', None)
        if header is not None and hasattr(header.stamp, 'to_sec'):
            t = header.stamp.to_sec()
            stamp = t if t > 0 else None
        return d.id, p.x, p.y, p.z, stamp
    mid, x, y, z = d
    return mid, x, y, z, None


def measurement_target(name=None, x_real=None, z_real=None, out_dir=None):
    """The true position and the output file of one measurement.

    Either ``name`` (the thesis' way: ``'1-2_2'`` or ``'data/1-2_2'``, the file
    is ``name + '.csv'``) or both ``x_real`` and ``z_real`` (the file is
    ``<out_dir>/<measurement_name(x, z)>.csv``).  With both, they must agree.

    Returns
    -------
    (x_real, z_real, path) : (float, float, str)

    Raises
    ------
    ValueError
        Neither or half of them given, a malformed name, or a disagreement.
    """
    if (x_real is None) != (z_real is None):
        raise ValueError('give both the true x and z (m), or a name like 1-2_2')
    if name is None and x_real is None:
        raise ValueError('no position: give a name like 1-2_2 (x = 1.2 m, z = 2 m) or '
                         'the true x and z (m)')
    if name is not None:
        stem = name[:-4] if name.lower().endswith('.csv') else name
        xn, zn = parse_measurement_name(stem)
        if x_real is not None and (abs(xn - x_real) > 1e-9 or abs(zn - z_real) > 1e-9):
            raise ValueError('name %r says (%g, %g) but the position given is (%g, %g)'
                             % (name, xn, zn, x_real, z_real))
        path = stem + '.csv'
        if out_dir is not None and not os.path.dirname(stem):
            path = os.path.join(out_dir, path)
        return xn, zn, path
    x_real, z_real = float(x_real), float(z_real)
    path = measurement_name(x_real, z_real) + '.csv'
    return x_real, z_real, os.path.join(out_dir, path) if out_dir is not None else path


def append_table_row(path, row):
    """Append ``real_x real_z meas_x meas_z`` of a measurement to a calibration table.

    The table is the layout of thesis Figure 9.17 (``test/data/fig9_17.tsv``,
    read by :func:`measurement_files.read_calibration_table`); a new file gets the
    header line first.

    Parameters
    ----------
    path : str
    row : measurement_files.MeasurementRow
    """
    new = not os.path.exists(path) or os.path.getsize(path) == 0
    with open(path, 'a') as f:
        if new:
            f.write('real_x\treal_z\tmeas_x\tmeas_z\n')
        f.write('\t'.join(repr(float(v)) for v in (row.x_real, row.z_real, row.x_mean,
                                                   row.z_mean)) + '\n')
