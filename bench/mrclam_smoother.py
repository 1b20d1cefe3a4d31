"""Gated batch least-squares smoother (GTSAM) on one MRCLAM robot, with OUR noise models.

Run by ``bench/mrclam`` inside the bench venv ``build_ws/venv-gtsam`` (gtsam, numpy, PyYAML;
no ROS)::

    build_ws/venv-gtsam/bin/python bench/mrclam_smoother.py CONFIG ROBOT OUT.npz [--readme]

The problem is the one the EKF solves, term for term:

* key poses at the first odometry (the EKF's start, prior = its ``initial_pose`` /
  ``initial_pose_sigma``), at every marker frame, and at least every ``KEY_SPACING`` s;
* between consecutive keys, the commands integrated with the EKF's motion model and noise
  (``mrclam_motion.preintegrate``: ``odom_delay``, ``odom_twist_scale``, ``odom_twist_hold: next``,
  ``integrator_noise: velocity``), a ``BetweenFactorPose2`` whose covariance is the
  increment's, moved into the end pose's tangent frame;
* every sighting the corrector accepts (same ids, range gate, sensor model, and the EKF's
  ``measurement_covariance``: σ scale and floor), in the robot frame, as a
  ``BearingRangeFactor2D`` whose covariance is the Cartesian one carried through the
  Jacobian of (bearing, range) at the measured point (the same Gaussian to first order).

``--readme`` uses the README's reference models instead (σr = 0.3 m, σb = 0.01 rad per
sighting; no lag, no speed scale), to check this smoother against the README's figures.

Recipe (the dataset README's): iSAM2 in time order (Huber; a sighting more than
``COARSE_BEARING`` rad or ``COARSE_RANGE`` m off the current estimate is held back), then
Levenberg–Marquardt on everything with Huber, then repeatedly: drop every sighting whose
Gaussian squared Mahalanobis residual fails the 99 % χ² gate (2 dof, 9.21), re-solve with
Huber, until the dropped set no longer changes. Output (npz): ``t`` (the EKF's pose stamps),
``pose`` (N, 3) the smoothed trajectory there (key pose ⊕ the commands since),
``pose_online`` (N, 3) the iSAM2 estimate of the latest key given the data up to it ⊕ the
commands since (an incremental, relinearising *filter* on the same graph, Huber but not
χ²-gated), ``cov``
(N, 3, 3) the key pose's marginal in the world frame, ``lm_ids``, ``lm_xy``, ``lm_cov``,
``stats`` (JSON).
"""
import argparse
import json
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), 'src'))

import gtsam  # noqa: E402
import numpy as np  # noqa: E402

from ar_markers_correction.datasets import mrclam, mrclam_motion  # noqa: E402
from ar_markers_correction.filters.angles import wrap_angle  # noqa: E402
from ar_markers_correction.core.pipeline_runner import PipelineRunner  # noqa: E402

KEY_SPACING = 1.0          # s, longest interval between key poses
MIN_KEY_GAP = 0.01         # s, a frame this close after a key shares its pose (1 mm at 0.1 m/s)
HUBER_K = 1.345            # Huber threshold on the whitened residual norm
GATE = 9.2103              # χ²(2) at 99 %
COARSE_BEARING = 1.0       # rad, iSAM2 holds back sightings this far off the estimate
COARSE_RANGE = 3.0         # m
MAX_GATE_ROUNDS = 20
README_SIGMA_R, README_SIGMA_B = 0.3, 0.01
README_EKF = {'odom_delay': 0.0, 'odom_twist_scale': [1.0, 1.0, 1.0]}


def X(k):
    return gtsam.symbol('x', k)


def L(i):
    return gtsam.symbol('l', i)


def sightings_in_base(conv, cfg, readme=False):
    """Accepted sightings: list of (t, id, bearing, range, Σ (2, 2) over [bearing, range])."""
    runner = PipelineRunner(**mrclam.runner_args(cfg))
    out = []
    for t, dets in mrclam.frames(conv.sightings):
        for m in runner.correct(dets):
            bx, by = float(m.position[0]), float(m.position[1])
            r = math.hypot(bx, by)
            b = math.atan2(by, bx)
            if readme:
                S = np.diag([README_SIGMA_B ** 2, README_SIGMA_R ** 2])
            else:
                R = runner.ekf.measurement_covariance(np.diag(np.asarray(m.deviation[:2]) ** 2),
                                                      (bx, by))
                J = np.array([[-by / r ** 2, bx / r ** 2], [bx / r, by / r]])
                S = J.dot(R).dot(J.T)
            out.append((t, int(m.id), b, r, 0.5 * (S + S.T)))
    return out


def key_times(t_first, t_last, frame_times):
    keys = [t_first]
    for t in sorted(set(frame_times)) + [t_last]:
        if t < keys[-1] + MIN_KEY_GAP:
            continue
        while t - keys[-1] > KEY_SPACING:
            keys.append(keys[-1] + KEY_SPACING)
        keys.append(t)
    return np.array(keys)


def between_noise(inc, cov):
    c, s = math.cos(inc[2]), math.sin(inc[2])
    J = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])   # start frame -> end body
    S = J.dot(cov).dot(J.T)
    S = 0.5 * (S + S.T) + np.eye(3) * 1e-10   # keeps a near-zero interval well conditioned
    return gtsam.noiseModel.Gaussian.Covariance(S)


def huber(noise):
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K),
                                          noise)


def meas_factor(k, s, robust=True):
    _, lid, b, r, S = s
    noise = gtsam.noiseModel.Gaussian.Covariance(S)
    return gtsam.BearingRangeFactor2D(X(k), L(lid), gtsam.Rot2(b), r,
                                      huber(noise) if robust else noise)


def predicted(pose, lm):
    d = pose.transformTo(lm)
    return math.atan2(d[1], d[0]), math.hypot(d[0], d[1])


def solve(conv, cfg, readme=False, readme_motion=None):
    """``readme``: the README's sensor model; ``readme_motion`` (default: = ``readme``):
    its motion model (no lag, no speed scale)."""
    ekf = dict(cfg['ekf'])
    if readme if readme_motion is None else readme_motion:
        ekf.update(README_EKF)
    cfg = dict(cfg, ekf=ekf)
    timing = {}
    t0 = time.time()
    pieces = mrclam_motion.command_pieces(conv, ekf)
    delay = float(ekf.get('odom_delay', 0.0))
    odom_t = np.unique(conv.odom_t) + delay
    sights = [s for s in sightings_in_base(conv, cfg, readme) if odom_t[0] <= s[0] <= odom_t[-1]]
    keys = key_times(odom_t[0], odom_t[-1], [s[0] for s in sights])
    inc, cov, samples = mrclam_motion.preintegrate(pieces, keys, ekf, sample_times=odom_t)
    key_of = dict((s[0], int(np.searchsorted(keys, s[0], side='right')) - 1) for s in sights)
    timing['preintegrate_s'] = time.time() - t0

    pose0 = gtsam.Pose2(*[float(c) for c in conv.dead_reckoning[0]])
    sig0 = np.asarray(ekf.get('initial_pose_sigma', [1e-3, 1e-3, 1e-3]), dtype=float)
    prior = gtsam.PriorFactorPose2(X(0), pose0, gtsam.noiseModel.Diagonal.Sigmas(sig0))
    betweens = [gtsam.BetweenFactorPose2(X(k), X(k + 1), gtsam.Pose2(*inc[k]),
                                         between_noise(inc[k], cov[k]))
                for k in range(len(keys) - 1)]
    by_key = {}
    for i, s in enumerate(sights):
        by_key.setdefault(key_of[s[0]], []).append(i)

    # 1. iSAM2 in time order
    t1 = time.time()
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(0.01)
    params.relinearizeSkip = 1
    isam = gtsam.ISAM2(params)
    g = gtsam.NonlinearFactorGraph()
    v = gtsam.Values()
    g.add(prior)
    v.insert(X(0), pose0)
    known = set()
    held = 0
    online = []     # the iSAM2 estimate of each key pose given the data up to it (a filter)
    pose = pose0
    for k in range(len(keys)):
        if k > 0:
            g.add(betweens[k - 1])
            pose = pose.compose(gtsam.Pose2(*inc[k - 1]))
            v.insert(X(k), pose)
        for i in by_key.get(k, []):
            _, lid, b, r, _ = sights[i]
            if lid not in known:
                v.insert(L(lid), pose.transformFrom(np.array([r * math.cos(b), r * math.sin(b)])))
                known.add(lid)
            else:
                pb, pr = predicted(pose, isam.calculateEstimatePoint2(L(lid)))
                if abs(wrap_angle(b - pb)) > COARSE_BEARING or abs(r - pr) > COARSE_RANGE:
                    held += 1
                    continue
            g.add(meas_factor(k, sights[i]))
        isam.update(g, v)
        g = gtsam.NonlinearFactorGraph()
        v = gtsam.Values()
        pose = isam.calculateEstimatePose2(X(k))
        online.append((pose.x(), pose.y(), pose.theta()))
    est = isam.calculateEstimate()
    timing['isam2_s'] = time.time() - t1

    # 2. LM with Huber on everything, 3. the χ² gate loop
    t2 = time.time()
    kept = np.ones(len(sights), dtype=bool)
    rounds = []
    lm_params = gtsam.LevenbergMarquardtParams()
    lm_params.setMaxIterations(100)
    lm_params.setRelativeErrorTol(1e-7)
    gauss = [meas_factor(key_of[s[0]], s, robust=False) for s in sights]

    def graph_of(kept):
        """The prior, every odometry factor and the kept sightings (Huber)."""
        graph = gtsam.NonlinearFactorGraph()
        graph.add(prior)
        for f in betweens:
            graph.add(f)
        for i in np.flatnonzero(kept):
            graph.add(meas_factor(key_of[sights[i][0]], sights[i]))
        return graph

    for rnd in range(MAX_GATE_ROUNDS + 1):
        graph = graph_of(kept)
        est = gtsam.LevenbergMarquardtOptimizer(graph, est, lm_params).optimize()
        d2 = np.array([2.0 * f.error(est) for f in gauss])
        new = d2 <= GATE
        rounds.append({'dropped': int(np.sum(~new)), 'changed': int(np.sum(new != kept)),
                       'error': float(graph.error(est))})
        if np.array_equal(new, kept) and rnd > 0:
            break
        kept = new
    timing['batch_s'] = time.time() - t2

    # outputs: dense trajectory and marginals
    t3 = time.time()
    final = graph_of(kept)
    key_pose = np.array([[p.x(), p.y(), p.theta()] for p in
                         (est.atPose2(X(k)) for k in range(len(keys)))])
    key_cov = np.zeros((len(keys), 3, 3))
    lm_ids = sorted(known)
    lm_cov = np.zeros((len(lm_ids), 2, 2))
    try:
        marg = gtsam.Marginals(final, est)
        for k in range(len(keys)):
            c, s = math.cos(key_pose[k, 2]), math.sin(key_pose[k, 2])
            Rw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            key_cov[k] = Rw.dot(marg.marginalCovariance(X(k))).dot(Rw.T)
        for j, lid in enumerate(lm_ids):
            lm_cov[j] = marg.marginalCovariance(L(lid))
    except RuntimeError as err:   # an indeterminate system: no covariances
        print('marginals failed: %s' % err, file=sys.stderr)
        key_cov[:] = np.nan
        lm_cov[:] = np.nan
    ts, poses, covs, onl = [], [], [], []
    for t, k, d in samples:
        p = est.atPose2(X(k)).compose(gtsam.Pose2(*d))
        ts.append(t)
        poses.append((p.x(), p.y(), p.theta()))
        covs.append(key_cov[k])
        q = gtsam.Pose2(*online[k]).compose(gtsam.Pose2(*d))
        onl.append((q.x(), q.y(), q.theta()))
    lm_xy = np.array([est.atPoint2(L(i)) for i in lm_ids]).reshape(-1, 2)
    timing['marginals_s'] = time.time() - t3
    stats = {'keys': int(len(keys)), 'sightings': int(len(sights)), 'held_isam2': int(held),
             'dropped': int(np.sum(~kept)), 'rounds': rounds, 'timing': timing,
             'readme_models': bool(readme)}
    return {'t': np.array(ts), 'pose': np.array(poses), 'cov': np.array(covs),
            'pose_online': np.array(onl),
            'lm_ids': np.array(lm_ids), 'lm_xy': lm_xy, 'lm_cov': lm_cov,
            'stats': json.dumps(stats)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('config')
    ap.add_argument('robot', type=int)
    ap.add_argument('out')
    ap.add_argument('--data', default=None, help='dataset directory (default: found)')
    ap.add_argument('--readme', action='store_true', help="the README's reference models")
    ap.add_argument('--readme-sensor', action='store_true', help="only the README's sensor model")
    ap.add_argument('--ekf', default='', help='JSON of EKF overrides on top of the config')
    args = ap.parse_args(argv)
    data = args.data or mrclam.find_dataset()
    cfg = mrclam.load_config(args.config)
    if args.ekf:
        cfg['ekf'].update(json.loads(args.ekf))
    conv = mrclam.convert(data, args.robot)
    t0 = time.time()
    res = solve(conv, cfg, args.readme or args.readme_sensor, args.readme)
    np.savez(args.out, **res)
    st = json.loads(str(res['stats']))
    print('robot %d: %d keys, %d sightings, %d dropped, %d gate rounds, %.1f s'
          % (args.robot, st['keys'], st['sightings'], st['dropped'], len(st['rounds']),
             time.time() - t0))
    return 0


if __name__ == '__main__':
    sys.exit(main())
