"""A private roscore for the live tests (not a test module): its own port, its processes
stopped and the environment restored whatever happens."""
import contextlib
import multiprocessing
import os
import shutil
import subprocess
import traceback

import pytest


def skip_without_ros(*modules):
    """Skip the calling test module (at its import) unless rospy, the package's messages,
    ``modules`` and a sourced workspace with roscore are there."""
    for name in ('rospy', 'ar_markers_correction.msg') + modules:
        pytest.importorskip(name)
    if shutil.which('roscore') is None or subprocess.call(
            ['rospack', 'find', 'ar_markers_correction'], stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL) != 0:
        pytest.skip('the catkin workspace is not sourced', allow_module_level=True)


@contextlib.contextmanager
def private_ros(tmp_path):
    """A roscore on a free port, its logs in ``tmp_path``; yields ``(env, start)``, where
    ``start(name, cmd)`` starts a process with that environment (its output in
    ``tmp_path/name.log``). ``os.environ`` points at the roscore until the end; every process
    started is stopped then, the newest first."""
    from ar_markers_correction.tools import replay
    port = replay.free_port()
    env = replay._replay_env(port, str(tmp_path))
    procs, logs = [], []

    def start(name, cmd):
        logs.append(open(os.path.join(str(tmp_path), name + '.log'), 'w'))
        procs.append(subprocess.Popen(cmd, env=env, stdout=logs[-1], stderr=subprocess.STDOUT,
                                      preexec_fn=os.setsid))
    saved = dict(os.environ)
    try:
        start('roscore', ['roscore', '-p', str(port)])
        assert replay._wait_for_master(env), 'roscore did not start'
        os.environ.update(env)
        yield env, start
    finally:
        for p in reversed(procs):
            replay._stop(p)
        for f in logs:
            f.close()
        os.environ.clear()
        os.environ.update(saved)


def in_child(fn, timeout=300.0):
    """``fn()`` run in a forked child process; its return value (picklable).

    ``rospy.init_node`` can run once per process, and each live test talks to its own roscore:
    the part of a test that is a ROS node runs in a child of its own. A failure there (an
    assertion, an error, ``timeout`` s passing) fails the test with the child's traceback.
    """
    ctx = multiprocessing.get_context('fork')
    receive, send = ctx.Pipe(duplex=False)

    def target():
        try:
            out = (True, fn())
        except BaseException:
            out = (False, traceback.format_exc())
        send.send(out)
    proc = ctx.Process(target=target)
    proc.start()
    try:
        if not receive.poll(timeout):
            raise AssertionError('the test\'s ROS node did not finish in %g s' % timeout)
        ok, value = receive.recv()
    finally:
        proc.join(10.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
    if not ok:
        raise AssertionError('in the test\'s ROS node (child process):\n' + value)
    return value
