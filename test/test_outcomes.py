"""core.outcomes directly: Status (a str enum, ``used``), FrameResult and
OdomResult.last_applied, against hand-written expectations."""
from ar_markers_correction.core.outcomes import FrameResult, OdomResult, Status

#: Every status and its text, as the pipeline's logs and /diagnostics counters read them.
TEXTS = {'OK': 'ok', 'FIRST': 'first', 'RESET': 'reset', 'STALE': 'stale',
         'NON_FINITE': 'non_finite', 'QUEUED': 'queued', 'TOO_OLD': 'too_old',
         'NO_ODOM': 'no_odom', 'IMPLAUSIBLE': 'implausible', 'ZERO_STAMP': 'zero_stamp',
         'FUTURE': 'future'}


def test_status_has_exactly_the_documented_members_and_texts():
    assert dict((m.name, m.value) for m in Status) == TEXTS


def test_status_compares_equal_to_its_text_and_prints_as_it():
    for name, text in TEXTS.items():
        member = Status[name]
        assert isinstance(member, str)
        assert member == text
        assert str(member) == text
        assert '%s' % member == text
        assert Status(text) is member


def test_status_is_a_key_of_a_counter_dict_keyed_by_text():
    counters = {'ok': 3, 'stale': 1}
    assert counters[Status.OK] == 3
    assert counters[Status.STALE] == 1


def test_status_used_only_for_ok_first_and_reset():
    used = set(m.name for m in Status if m.used)
    assert used == {'OK', 'FIRST', 'RESET'}
    for name in ('STALE', 'NON_FINITE', 'QUEUED', 'TOO_OLD', 'NO_ODOM'):
        assert Status[name].used is False


def test_frame_result_fields_are_stamp_then_status():
    r = FrameResult(12.5, Status.QUEUED)
    assert r.stamp == 12.5 and r.status is Status.QUEUED
    assert tuple(r) == (12.5, Status.QUEUED)
    assert FrameResult._fields == ('stamp', 'status')


def test_odom_result_fields_are_status_then_applied():
    r = OdomResult(Status.OK, ())
    assert r.status is Status.OK and r.applied == ()
    assert OdomResult._fields == ('status', 'applied')


def test_last_applied_is_none_when_no_frame_was_released():
    assert OdomResult(Status.OK, ()).last_applied() is None


def test_last_applied_is_none_when_no_released_frame_was_used():
    applied = (FrameResult(1.0, Status.TOO_OLD), FrameResult(1.1, Status.TOO_OLD))
    assert OdomResult(Status.OK, applied).last_applied() is None


def test_last_applied_is_the_newest_ok_frame_skipping_later_dropped_ones():
    applied = (FrameResult(1.0, Status.OK), FrameResult(1.2, Status.OK),
               FrameResult(1.3, Status.TOO_OLD))
    assert OdomResult(Status.OK, applied).last_applied() == 1.2


def test_last_applied_skips_an_earlier_dropped_frame():
    applied = (FrameResult(2.0, Status.TOO_OLD), FrameResult(2.5, Status.OK))
    assert OdomResult(Status.RESET, applied).last_applied() == 2.5


def test_last_applied_takes_the_last_in_release_order():
    # frames are released in stamp order: the last OK one is the newest
    applied = tuple(FrameResult(0.1 * k, Status.OK) for k in range(1, 6))
    assert OdomResult(Status.OK, applied).last_applied() == 0.1 * 5
