"""Helpers of the rostest checkers (test/check_*.py); needs a running master (rospy).

Why :func:`wait_for_subscriber_on_node`: rospy's publisher writes its connection header and
*then* adds the connection to its list, so a subscriber sees itself connected (its
``get_num_connections()`` is 1) a moment before the publisher sends to it; on a loaded
machine that moment lasted long enough to lose the first ~30 outputs of a node. The
publisher's own view, from its XML-RPC ``getBusInfo``, is the one that counts.
"""
import time
from xmlrpc.client import ServerProxy

import rosgraph
import rospy


def wait_until(cond, timeout, what, poll=0.01):
    """Poll ``cond()`` until it is true; AssertionError naming ``what`` after ``timeout`` s."""
    end = time.time() + timeout
    while time.time() < end and not rospy.is_shutdown():
        if cond():
            return
        time.sleep(poll)
    raise AssertionError('timed out after %.0f s waiting for %s' % (timeout, what))


def node_publishes_to_me(node, topic):
    """True when ``node``'s publisher of ``topic`` has this node in its connection list."""
    try:
        uri = rosgraph.Master(rospy.get_caller_id()).lookupNode(node)
        code, _, info = ServerProxy(uri).getBusInfo(rospy.get_caller_id())
    except Exception:  # not registered yet, or busy: ask again
        return False
    if code != 1:
        return False
    me = rospy.get_caller_id()
    return any(len(c) > 4 and c[2] == 'o' and c[4] == topic and c[1] == me for c in info)


def wait_for_subscriber_on_node(node, topic, timeout=20.0):
    """Wait until ``node`` sends ``topic`` to this node (see the module docstring)."""
    wait_until(lambda: node_publishes_to_me(node, topic), timeout,
               '%s to add this node as a subscriber of %s' % (node, topic), poll=0.05)


def wait_for_publisher_connections(pub, timeout=20.0, n=1):
    """Wait until the publisher ``pub`` of this node has ``n`` subscribers connected."""
    wait_until(lambda: pub.get_num_connections() >= n, timeout,
               'a subscriber of %s' % pub.resolved_name, poll=0.02)
