"""Replay a bag through ``corrector.launch`` on a private roscore and record the outputs.

Used by ``scripts/demo`` and by tests. Each replay starts its own ``roscore`` on a free port
(its own ``ROS_MASTER_URI``, so it never meets another master), launches the system with
``use_sim_time:=true``, records the outputs with ``rosbag record``, plays the input with
``rosbag play --clock`` and stops every process it started, in reverse order, whatever
happens (SIGINT, then SIGTERM, then SIGKILL on the process group).
"""
import os
import signal
import socket
import subprocess
import sys
import time

RECORD_TOPICS = ['/odom', '/odomNoise', '/turtlebotEKF/pose', '/turtlebotEKF/path',
                 '/turtlebotEKF/map', '/correctedPosition', '/ground_truth/markers',
                 '/diagnostics']


def free_port():
    """A TCP port free on 127.0.0.1 now (for a private roscore)."""
    s = socket.socket()
    s.bind(('127.0.0.1', 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _stop(proc, timeout=10.0):
    if proc is None or proc.poll() is not None:
        return
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except OSError:
            return
        try:
            proc.wait(timeout)
            return
        except subprocess.TimeoutExpired:
            continue


def _wait_for_master(env, timeout=30.0):
    end = time.time() + timeout
    while time.time() < end:
        if subprocess.call(['rosnode', 'list'], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL) == 0:
            return True
        time.sleep(0.3)
    return False


def _wait_for_nodes(env, names, timeout=30.0):
    end = time.time() + timeout
    while time.time() < end:
        out = subprocess.run(['rosnode', 'list'], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.DEVNULL, universal_newlines=True).stdout
        if all(n in out.split() for n in names):
            return True
        time.sleep(0.3)
    return False


def _replay_env(port, log_dir):
    """The environment of a replay's processes: its own master on ``port``, logs in
    ``log_dir``, /usr/bin first on PATH."""
    env = dict(os.environ)
    env['ROS_MASTER_URI'] = 'http://127.0.0.1:%d' % port
    env['ROS_HOSTNAME'] = '127.0.0.1'
    env.pop('ROS_IP', None)
    env['ROS_HOME'] = os.path.join(log_dir, 'ros_home')
    env['PATH'] = '/usr/bin:' + env.get('PATH', '')
    return env


def _play(start, log_dir, in_bag, rate, progress, duration, rec):
    """Play ``in_bag`` (``rosbag play --clock``) to its end while ``rec`` records.

    ``start(name, cmd)`` starts a process; ``progress`` is called about once a second.

    Raises
    ------
    RuntimeError
        When the recorder dies or ``rosbag play`` fails.
    """
    play = start('play', ['rosbag', 'play', '--clock', '-q', '-r', str(rate), in_bag])
    t0 = time.time()
    while play.poll() is None:
        time.sleep(1.0)
        if progress is not None and duration:
            progress(min(1.0, (time.time() - t0) * rate / duration))
        if rec.poll() is not None:
            raise RuntimeError('rosbag record died (see %s/record.log)' % log_dir)
    if play.returncode != 0:
        raise RuntimeError('rosbag play failed (see %s/play.log)' % log_dir)


def _start_system(start, env, port, log_dir, args):
    """Start ``roscore`` on ``port``, set ``/use_sim_time`` and start ``corrector.launch`` with
    ``args``; returns when its nodes are up.

    ``start(name, cmd)`` starts a process.

    Raises
    ------
    RuntimeError
        When the master or the launch's nodes do not come up.
    """
    start('roscore', ['roscore', '-p', str(port)])
    if not _wait_for_master(env):
        raise RuntimeError('roscore on port %d did not come up (see %s)' % (port, log_dir))
    subprocess.check_call(['rosparam', 'set', '/use_sim_time', 'true'], env=env)
    start('launch', ['roslaunch', 'ar_markers_correction', 'corrector.launch']
          + ['%s:=%s' % kv for kv in sorted(args.items())])
    nodes = ['/ar_marker_corrector', '/turtlebotEKF']
    if args.get('noise', 'true') != 'false':
        nodes.append('/odomNoise')
    if not _wait_for_nodes(env, nodes):
        raise RuntimeError('corrector.launch did not start %s (see %s/launch.log)'
                           % (nodes, log_dir))


def replay(in_bag, out_bag, launch_args=None, rate=1.0, log_dir=None, progress=None,
           duration=None, topics=None):
    """Replay ``in_bag`` through ``corrector.launch`` and record ``topics`` to ``out_bag``.

    Parameters
    ----------
    launch_args : dict
        Extra ``corrector.launch`` args (``use_sim_time`` is forced true, ``rviz`` defaults
        to false).
    rate : float
        ``rosbag play -r``.
    progress : callable(float) or None
        Called with the fraction of the bag played, about once a second.
    duration : float or None
        Length of the bag (s), for ``progress``.

    Returns
    -------
    dict
        ``{'wall_time': s, 'logs': dir}``.
    """
    log_dir = log_dir or os.path.dirname(os.path.abspath(out_bag))
    port = free_port()
    env = _replay_env(port, log_dir)
    args = {'use_sim_time': 'true', 'rviz': 'false'}
    args.update(dict((k, str(v)) for k, v in (launch_args or {}).items()))
    procs = []
    logs = {}

    def start(name, cmd):
        logs[name] = open(os.path.join(log_dir, name + '.log'), 'w')
        p = subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT,
                             preexec_fn=os.setsid)
        procs.append(p)
        return p

    t_start = time.time()
    try:
        _start_system(start, env, port, log_dir, args)
        rec = start('record', ['rosbag', 'record', '-O', out_bag, '__name:=demo_record']
                    + list(topics or RECORD_TOPICS))
        time.sleep(1.5)
        _play(start, log_dir, in_bag, rate, progress, duration, rec)
        time.sleep(1.5)   # let the last messages reach the recorder
    finally:
        for p in reversed(procs):
            _stop(p)
        for f in logs.values():
            f.close()
    if progress is not None:
        progress(1.0)
    return {'wall_time': time.time() - t_start, 'logs': log_dir}


def progress_bar(label, width=30, stream=sys.stdout, step=25):
    """A callable(fraction) drawing ``label [#####.....]  42 %`` on one line of a terminal;
    when ``stream`` is not a terminal (a log, a pipe) it writes a plain line ``label: 50 %``
    every ``step`` per cent instead (no carriage returns filling the log)."""
    state = {'last': -1}
    tty = bool(getattr(stream, 'isatty', lambda: False)())

    def draw(frac):
        pct = int(round(100 * frac))
        if pct == state['last'] or (not tty and pct // step == state['last'] // step
                                    and pct < 100):
            return
        state['last'] = pct
        if not tty:
            stream.write('  %s: %d %%\n' % (label, pct))
        else:
            n = int(round(width * frac))
            stream.write('\r  %-28s [%s%s] %3d %%' % (label, '#' * n, '.' * (width - n), pct))
            if pct >= 100:
                stream.write('\n')
        stream.flush()
    return draw
