"""core.input_health: what /diagnostics says about one input, against hand-counted periods."""
from ar_markers_correction.core.input_health import ERROR, FUTURE_OF_CLOCK, OK, WARN, InputHealth


def test_sequence_gaps_are_lost_messages_per_publisher_and_a_restart_is_not():
    h = InputHealth('odom')
    for seq in (1, 2, 3, 7, 8):          # 4, 5, 6 lost
        h.receive(10.0, seq, 'a')
        h.use()
    for seq in (100, 102):               # another publisher: 101 lost
        h.receive(10.0, seq, 'b')
        h.use()
    h.receive(10.0, 1, 'a')              # a restart (bag looped): not a loss
    h.receive(10.0, 0, 'a')              # no sequence number: not checked
    assert h.lost == 4
    level, message, values = h.report(1.0)
    assert level == WARN and '4 lost (sequence gaps)' in message
    assert dict(values)['lost (sequence gaps)'] == 4
    assert h.report(1.0)[0] == OK        # a new period


def test_refusing_every_message_is_an_error_naming_the_reasons():
    h = InputHealth('odom')
    for k in range(5):
        h.receive(10.0 + k, k + 1)
        h.refuse('implausible' if k < 3 else 'future')
    level, message, _ = h.report(1.0)
    assert level == ERROR
    assert message == 'odom: refusing every message (implausible 3, future 2)'
    h.receive(20.0, 6)
    h.use()
    h.receive(20.1, 7)
    h.refuse('stale')
    level, message, values = h.report(1.0)
    assert level == WARN and message == 'odom: refused 1 of 2 (stale 1)'
    assert dict(values)['refused implausible'] == 3 and dict(values)['used'] == 1


def test_a_rate_below_the_expected_one_warns_and_is_counted():
    h = InputHealth('odom', expected_rate=10.0)
    for k in range(9):
        h.receive(float(k))
        h.use()
    level, message, values = h.report(1.0)
    assert level == WARN and 'rate 9.0 Hz below 10 Hz' in message
    for k in range(10):
        h.receive(float(k))
        h.use()
    assert h.report(1.0)[0] == OK
    assert h.slow_periods == 1


def test_a_stamp_ahead_of_the_running_clock_is_refused_and_none_without_a_clock():
    h = InputHealth('markers', max_clock_lead=5.0)
    assert h.receive(105.0, now=100.0) is None
    assert h.receive(105.001, now=100.0) == FUTURE_OF_CLOCK
    assert h.receive(1e9, now=0.0) is None          # no clock running (sim time before /clock)
    assert h.refused == {FUTURE_OF_CLOCK: 1}


def test_a_resubscription_forgets_the_sequence_numbers_without_counting_a_loss():
    h = InputHealth('image')
    for seq in (1, 2, 3):
        h.receive(0.1 * seq, seq, '/camera')
    h.resubscribed()                     # lazy detector: nobody listened for a while
    h.receive(5.0, 90, '/camera')
    h.receive(5.1, 92, '/camera')        # one image lost after the new subscription
    assert dict(h.report(1.0)[2])['lost (sequence gaps)'] == 1
