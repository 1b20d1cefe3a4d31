"""The EKF-SLAM landmark map as a YAML file (ROS-free), so that a restart loses nothing.

``turtlebotEKF.py`` with ``~map_file`` writes its map every ``~map_save_period`` seconds and at
shutdown, atomically (a temporary file renamed over the old one: a crash mid-write leaves the
previous map), and starts from it when it exists (``~load_map``).

Format::

    frame_id: map
    stamp: 1600000075.1          # s, the filter step the map is from
    landmarks:
    - {id: 16, x: 1.0, y: 2.0, covariance: [cxx, cxy, cyx, cyy], observations: 42}
    joint_covariance:            # optional: 2n rows of 2n, landmarks in the order above
    - [cxx, cxy, ...]

``joint_covariance`` is the landmarks' joint covariance (what SLAM knows of their
correlations; its 2 × 2 diagonal blocks are the ``covariance`` entries). A file without it
(written before it existed, or by hand) reads as block diagonal: uncorrelated landmarks.
"""
import collections
import math
import os
import tempfile

import numpy as np
import yaml


#: Relative tolerance of the joint covariance checks (symmetry, PSD, diagonal blocks).
JOINT_RTOL = 1e-9

#: What :func:`load_saved_map` returns: ``entries`` ``OrderedDict`` id → (mean (2,),
#: cov (2, 2), observations) in the file's order, ``joint`` (2n, 2n) in that order,
#: ``frame_id``, ``stamp`` (s).
SavedMap = collections.namedtuple('SavedMap', 'entries joint frame_id stamp')


class MapFileError(ValueError):
    """A map file that cannot be read (the message names the file and the entry)."""


def save_map(path, entries, stamp=0.0, frame_id='map', joint=None):
    """Write ``entries`` (``{id: (mean, cov, observations)}``) to ``path`` atomically.

    ``joint``: their joint covariance (2n, 2n) in the order of ``entries``, written as
    ``joint_covariance`` (checked like :func:`load_saved_map` checks it: ValueError); None
    writes none (the file then reads as block diagonal).
    """
    data = {'frame_id': frame_id, 'stamp': float(stamp), 'landmarks': [
        {'id': int(mid), 'x': float(m[0]), 'y': float(m[1]),
         'covariance': [float(v) for v in np.asarray(c).reshape(-1)], 'observations': int(n)}
        for mid, (m, c, n) in entries.items()]}
    if joint is not None:
        joint = np.asarray(joint, dtype=float)
        problem = joint_problem(joint, [np.asarray(c, dtype=float).reshape(2, 2)
                                        for _, c, _ in entries.values()])
        if problem:
            raise ValueError('save_map %s: joint covariance %s' % (path, problem))
        data['joint_covariance'] = [[float(v) for v in row] for row in joint]
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        os.makedirs(folder)
    fd, tmp = tempfile.mkstemp(prefix='.map-', suffix='.yaml', dir=folder)
    try:
        with os.fdopen(fd, 'w') as f:
            yaml.safe_dump(data, f, default_flow_style=None, sort_keys=False)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


#: Largest map file read (bytes): 10,000 landmarks take ~1 MB.
MAX_MAP_BYTES = 16 * 1024 * 1024


def _read_yaml(path):
    """The YAML document of ``path`` (a mapping); MapFileError for anything else: unreadable,
    larger than :data:`MAX_MAP_BYTES`, not UTF-8, not YAML, nested too deep, not a mapping."""
    try:
        with open(path, 'rb') as f:
            raw = f.read(MAX_MAP_BYTES + 1)
    except (IOError, OSError) as err:
        raise MapFileError('%s: cannot read the map (%s)' % (path, err))
    if len(raw) > MAX_MAP_BYTES:
        raise MapFileError('%s: larger than %d bytes, not a map file' % (path, MAX_MAP_BYTES))
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as err:
        raise MapFileError('%s: not UTF-8 text (%s)' % (path, err))
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise MapFileError('%s: cannot read the map: not YAML (%s)'
                           % (path, str(err).splitlines()[0]))
    except (RecursionError, MemoryError) as err:
        raise MapFileError('%s: cannot read the map: nested too deep or too large (%s)'
                           % (path, type(err).__name__))
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise MapFileError('%s: the map must be a mapping {frame_id, stamp, landmarks}, got a '
                           '%s' % (path, type(data).__name__))
    return data


def load_saved_map(path):
    """The map file ``path`` as a :data:`SavedMap`, its joint covariance block diagonal when
    the file has none; MapFileError (and nothing else) for any content that is not a map."""
    data = _read_yaml(path)
    landmarks = data.get('landmarks') or []
    if not isinstance(landmarks, list):
        raise MapFileError('%s: landmarks must be a list, got a %s'
                           % (path, type(landmarks).__name__))
    entries = {}
    for k, e in enumerate(landmarks):
        try:
            if not isinstance(e, dict):
                raise TypeError('a %s' % type(e).__name__)
            mid = int(e['id'])
            mean = np.array([float(e['x']), float(e['y'])])
            cov = np.array([float(v) for v in e['covariance']]).reshape(2, 2)
            n = int(e.get('observations', 0))
            if not (-2 ** 31 <= mid < 2 ** 31 and 0 <= n < 2 ** 32):
                raise ValueError('id %d or observations %d out of range' % (mid, n))
        except (KeyError, TypeError, ValueError, OverflowError) as err:
            raise MapFileError('%s: landmarks[%d] is not {id, x, y, covariance[4]} (%s)'
                               % (path, k, err))
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
                and np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)):
            raise MapFileError('%s: landmarks[%d] (id %d) has a non-finite position or a '
                               'covariance that is not symmetric positive definite'
                               % (path, k, mid))
        if mid in entries:
            raise MapFileError('%s: id %d appears twice' % (path, mid))
        entries[mid] = (mean, cov, n)
    stamp = data.get('stamp', 0.0)
    if isinstance(stamp, bool) or not isinstance(stamp, (int, float)) \
            or not math.isfinite(stamp):
        raise MapFileError('%s: stamp %r is not a number' % (path, stamp))
    entries = collections.OrderedDict(entries)
    joint = _read_joint(path, data.get('joint_covariance'), entries)
    return SavedMap(entries, joint, str(data.get('frame_id', 'map')), float(stamp))


def load_map(path):
    """``({id: (mean, cov, observations)}, frame_id)`` of a map file; MapFileError (and
    nothing else) for any content that is not a map (:func:`load_saved_map` gives the joint
    covariance and the stamp too)."""
    saved = load_saved_map(path)
    return saved.entries, saved.frame_id


def block_diagonal(covs):
    """The (2n, 2n) joint covariance of uncorrelated landmarks of covariances ``covs``."""
    joint = np.zeros((2 * len(covs), 2 * len(covs)))
    for k, c in enumerate(covs):
        joint[2 * k:2 * k + 2, 2 * k:2 * k + 2] = c
    return joint


def joint_problem(joint, covs):
    """What is wrong with ``joint`` as the joint covariance of landmarks whose own
    covariances are ``covs`` (a list of (2, 2)), or '' when nothing is.

    It must be (2n, 2n), finite, symmetric and positive semi-definite (both within
    :data:`JOINT_RTOL` of its largest entry), its diagonal blocks ``covs``.
    """
    n = 2 * len(covs)
    if joint.shape != (n, n):
        return ('has shape %s, expected (%d, %d) for %d landmarks'
                % (joint.shape, n, n, len(covs)))
    if not np.all(np.isfinite(joint)):
        return 'has non-finite entries'
    if not n:
        return ''
    tol = JOINT_RTOL * max(float(np.max(np.abs(joint))), 1e-300)
    if np.max(np.abs(joint - joint.T)) > tol:
        return 'is not symmetric'
    if float(np.min(np.linalg.eigvalsh(0.5 * (joint + joint.T)))) < -tol * n:
        return 'is not positive semi-definite'
    for k, c in enumerate(covs):
        if np.max(np.abs(joint[2 * k:2 * k + 2, 2 * k:2 * k + 2] - c)) > tol:
            return ('has a diagonal block %d that is not the covariance of landmarks[%d]'
                    % (k, k))
    return ''


def _read_joint(path, rows, entries):
    """The ``joint_covariance`` of a file (block diagonal of ``entries`` when absent)."""
    covs = [c for _, c, _ in entries.values()]
    if rows is None:
        return block_diagonal(covs)
    try:
        joint = np.array([[float(v) for v in row] for row in rows], dtype=float)
    except (TypeError, ValueError) as err:
        raise MapFileError('%s: joint_covariance is not a list of rows of numbers (%s)'
                           % (path, err))
    if joint.size == 0:
        joint = joint.reshape(0, 0)
    problem = joint_problem(joint, covs)
    if problem:
        raise MapFileError('%s: joint_covariance %s' % (path, problem))
    return joint
