"""Write a simulated run (:class:`simulator.SimRun`) as a rosbag with the robot's topics.

No roscore is needed: the bag is written with the rosbag Python API. Topics and frames are
those of the TurtleBot pipeline, so ``rosbag play --clock`` through ``corrector.launch`` runs
the system exactly as on the robot:

* ``/odom`` (nav_msgs/Odometry, ``odom`` → ``base_link``, odom rate): the TRUE pose (world
  frame = ``odom`` = ``map``) and the true twist — the thesis' ground truth;
* ``/tf``: ``odom`` → ``base_link`` at the same stamps;
* ``/ar_detector/ar_markers`` (visualization_msgs/MarkerArray, every camera frame, empty ones
  included): id and MEASURED position in the camera optical frame
  (``camera_color_optical_frame``), stamped with the image time;
* ``/ground_truth/markers`` (visualization_msgs/MarkerArray, latched, once): the world's
  marker map, for rviz and for ``scripts/evaluate``.

The camera mount ``base_link → camera_aruco`` is NOT in the bag: ``corrector.launch``
publishes it (its ``cam_*`` args), as on the robot. :func:`mount_args` gives the args that
match the world.

Stamps are ``t0 + t`` with ``t0 = 1.6e9`` s: a stamp of 0 means "latest" to tf.
"""
import math

import numpy as np
import rosbag
from visualization_msgs.msg import MarkerArray

from ar_markers_correction.nodes.messages import (SIM_T0, detections_msg, odom_tf_msg, sim_stamp,
                                                  truth_markers_msg, truth_odometry_msg)

#: The bags' epoch (s), :data:`messages.SIM_T0`.
T0 = SIM_T0


def write_bag(run, path, progress=None):
    """Write ``run`` to the bag ``path``; ``progress(fraction)`` is called now and then.

    Returns
    -------
    dict
        Message counts per topic.
    """
    camera_frame = run.meta.get('camera_frame_id', 'camera_color_optical_frame')
    counts = {'/odom': 0, '/tf': 0, '/ar_detector/ar_markers': 0, '/ground_truth/markers': 0}
    latched = {'latching': '1'}
    frames = list(run.frames())
    n_total = len(run.t) + len(frames)
    done = 0
    with rosbag.Bag(path, 'w', compression=rosbag.Compression.NONE) as bag:
        gt = truth_markers_msg(run.t[0], run.marker_ids, run.marker_xyz)
        bag.write('/ground_truth/markers', gt, sim_stamp(run.t[0]),
                  connection_header=dict(latched, topic='/ground_truth/markers',
                                         type='visualization_msgs/MarkerArray',
                                         md5sum=MarkerArray._md5sum,
                                         message_definition=MarkerArray._full_text))
        counts['/ground_truth/markers'] += 1
        fi = 0
        for k in range(len(run.t)):
            # frames stamped before this odometry go first (bag order = time order)
            while fi < len(frames) and frames[fi][0] <= run.t[k]:
                t, dets = frames[fi]
                bag.write('/ar_detector/ar_markers', detections_msg(t, dets, camera_frame),
                          sim_stamp(t))
                counts['/ar_detector/ar_markers'] += 1
                fi += 1
                done += 1
            od = truth_odometry_msg(run.t[k], run.pose[k], run.twist[k])
            bag.write('/odom', od, od.header.stamp)
            bag.write('/tf', odom_tf_msg(od), od.header.stamp)
            counts['/odom'] += 1
            counts['/tf'] += 1
            done += 1
            if progress is not None and k % 500 == 0:
                progress(done / float(n_total))
        for t, dets in frames[fi:]:
            bag.write('/ar_detector/ar_markers', detections_msg(t, dets, camera_frame),
                      sim_stamp(t))
            counts['/ar_detector/ar_markers'] += 1
    if progress is not None:
        progress(1.0)
    return counts


def mount_args(run):
    """``corrector.launch`` args ``cam_x … cam_roll`` of the run's camera mount.

    ``run.camera_T`` is base_link ← optical; static_transform_publisher takes
    ``x y z yaw pitch roll`` (ZYX Euler angles of the rotation).
    """
    T = np.asarray(run.camera_T, dtype=float)
    R = T[:3, :3]
    yaw = math.atan2(R[1, 0], R[0, 0])
    pitch = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
    roll = math.atan2(R[2, 1], R[2, 2])
    return {'cam_x': T[0, 3], 'cam_y': T[1, 3], 'cam_z': T[2, 3],
            'cam_yaw': yaw, 'cam_pitch': pitch, 'cam_roll': roll}
