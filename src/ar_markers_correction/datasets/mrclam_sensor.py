"""MRCLAM sightings against the Vicon truth, and the camera's deviation model fitted to them.

ROS-free.  The errors of each sighting of a
:class:`~ar_markers_correction.datasets.mrclam.Conversion` against the landmark seen from the
Vicon pose (:func:`sighting_errors`), their robust spread
(:func:`calibration.sighting_fit.binned_robust_std`), and the ``polyX_dev`` /
``polyZ_dev`` of ``config/mrclam.yaml`` fitted from them (:func:`fit_sensor_model`,
``mrclam_to_bag --fit-sensor-model``).
"""
import numpy as np

from ar_markers_correction.calibration.fit import fit_poly2
from ar_markers_correction.calibration.sighting_fit import binned_robust_std
from ar_markers_correction.datasets.mrclam import interpolate_truth, range_bearing_to_optical
from ar_markers_correction.filters.angles import wrap_angle


def sighting_errors(conv, time_offset=0.0):
    """Each sighting against the Vicon truth: true and measured optical coordinates.

    Parameters
    ----------
    conv : Conversion
    time_offset : float
        Added to the sighting stamps before the truth is looked up (s).

    Returns
    -------
    dict of ndarray (K,)
        ``id``, ``range``, ``bearing`` (measured), ``range_true``, ``bearing_true``,
        ``x, z`` (measured optical), ``x_true, z_true``; rows without truth are left out.
    """
    s = conv.sightings
    pose = interpolate_truth(conv.truth_t, conv.truth_pose, s.t + time_offset)
    lm = np.array([conv.landmarks[int(i)] for i in s.id]).reshape(-1, 2)
    ok = np.all(np.isfinite(pose), axis=1)
    dx = lm[:, 0] - pose[:, 0]
    dy = lm[:, 1] - pose[:, 1]
    c, sn = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    bx, by = c * dx + sn * dy, -sn * dx + c * dy          # landmark in the robot frame
    r_true = np.hypot(bx, by)
    b_true = np.arctan2(by, bx)
    x, _, z = range_bearing_to_optical(s.range, s.bearing)
    out = {'id': s.id, 'range': s.range, 'bearing': s.bearing, 'range_true': r_true,
           'bearing_true': b_true, 'x': x, 'z': z, 'x_true': -by, 'z_true': bx}
    return dict((k, np.asarray(v)[ok]) for k, v in out.items())


def fit_sensor_model(convs, edges_x=None, edges_z=None, min_count=50):
    """Deviation model of the MRCLAM camera fitted to the sightings against the Vicon truth.

    Per sighting, the error along the line of sight (range − true range) and across it
    (range × wrapped bearing error, ≈ the lateral error). Their robust std
    (:func:`calibration.sighting_fit.robust_std`) per bin of the measured ``|z'|`` (along)
    and ``|x'|`` (across) is fitted with :func:`calibration.fit.fit_poly2`: ``polyZ_dev``
    (σ along the ray, to be read with ``measurement_cov_frame: ray``) and ``polyX_dev``
    (σ across it).

    Parameters
    ----------
    convs : sequence of Conversion
        The robots pooled.

    Returns
    -------
    dict
        ``polyX_dev``, ``polyZ_dev`` (lists), the bins ``x_bins``, ``z_bins``
        (``(centre, std, count)`` rows), ``n`` sightings used, ``max_range`` (m, the
        largest range).
    """
    errs = [sighting_errors(c) for c in convs]
    e = dict((k, np.concatenate([x[k] for x in errs])) for k in errs[0])
    along = e['range'] - e['range_true']
    across = e['range'] * wrap_angle(e['bearing'] - e['bearing_true'])
    edges_x = np.arange(0.0, 3.01, 0.25) if edges_x is None else edges_x
    edges_z = np.arange(0.0, 9.01, 0.5) if edges_z is None else edges_z
    cx, sx, nx = binned_robust_std(np.abs(e['x']), across, edges_x, min_count)
    cz, sz, nz = binned_robust_std(np.abs(e['z']), along, edges_z, min_count)
    return {'polyX_dev': [float(v) for v in fit_poly2(cx, sx)],
            'polyZ_dev': [float(v) for v in fit_poly2(cz, sz)],
            'x_bins': [list(r) for r in zip(cx.tolist(), sx.tolist(), nx.tolist())],
            'z_bins': [list(r) for r in zip(cz.tolist(), sz.tolist(), nz.tolist())],
            'n': int(along.size), 'max_range': float(np.max(e['range']))}
