"""The measurement noise R of one marker sighting, from the corrector's per-axis σ.

The corrector sends ``[x, y]`` in ``base_link`` with σx, σy; R is that covariance scaled by
``measurement_sigma_scale²`` with each σ floored at ``measurement_sigma_floor``
(:class:`BaseFrameCovariance`). A range/bearing sensor's error lies along and across the
line of sight instead (:class:`RayCovariance`, ``measurement_cov_frame: ray``; MRCLAM).
"""
import math

import numpy as np

from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.transforms import rot2

OPTIONS = OptionTable('measurement model', [
    option('measurement_sigma_floor', 0.02,
           "m, lower bound of a marker's σx, σy (simulated worlds: 0.005)",
           group='measurement model'),
    option('measurement_sigma_scale', 1.0, "multiplies the corrector's σ (model mismatch margin)",
           group='measurement model'),
    option('measurement_cov_frame', 'base',
           "the corrector's σx, σy along base_link's axes, or along / across the line of sight",
           choices=('base', 'ray'),
           group='measurement model'),
])


class BaseFrameCovariance(object):
    """``R = s² C`` symmetrised, each variance raised to at least ``floor²``."""

    def __init__(self, params):
        self.scale2 = float(params['measurement_sigma_scale']) ** 2
        self.floor2 = float(params['measurement_sigma_floor']) ** 2

    def __call__(self, cov, xy=None):
        """R (2, 2) of a sighting with the corrector's covariance ``cov`` (2, 2) at the
        base-frame position ``xy`` (2,)."""
        k, f = self.scale2, self.floor2
        a, b, c, d = np.asarray(cov, dtype=float).reshape(4).tolist()   # (2, 2), checked
        a, b, c, d = a * k, b * k, c * k, d * k           # the numbers of the array form:
        a, b, d = 0.5 * (a + a), 0.5 * (b + c), 0.5 * (d + d)        # s² C, symmetrized,
        ra, rd = f - a, f - d                                          # floored
        return np.array([[a + (ra if ra > 0.0 else 0.0), b],
                         [b, d + (rd if rd > 0.0 else 0.0)]])


class RayCovariance(BaseFrameCovariance):
    """The floored variances ``cov[0, 0]``, ``cov[1, 1]`` taken along and across the line of
    sight from the base origin and rotated by its bearing ``b = atan2(y, x)``:
    ``R = Rot(b) diag(cov[0, 0], cov[1, 1]) Rot(b)ᵀ``. Exact for a camera at the base
    origin; without ``xy`` the base-frame R."""

    def __call__(self, cov, xy=None):
        cov = BaseFrameCovariance.__call__(self, cov, xy)
        if xy is None:
            return cov
        rot = rot2(math.atan2(float(xy[1]), float(xy[0])))
        cov = rot.dot(np.diag(np.diag(cov))).dot(rot.T)
        return 0.5 * (cov + cov.T)


#: ``measurement_cov_frame`` → the class computing R.
COVARIANCE_FRAMES = {'base': BaseFrameCovariance, 'ray': RayCovariance}


def measurement_model(params):
    """The R model chosen by ``params['measurement_cov_frame']``."""
    return COVARIANCE_FRAMES[params['measurement_cov_frame']](params)
