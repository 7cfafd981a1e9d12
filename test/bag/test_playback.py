"""Playback logic of the player (:mod:`wip_control.bag.playback`), pure: fed times, no DDS.

The node itself (publishing, QoS, /clock on the wire) is covered by ``test_bag_ros.py``."""

from __future__ import annotations

import io

import pytest

from wip_control.bag import playback
from wip_control.bag.metadata import BagError

TOPICS = ['/wip/joint_states', '/clock', '/wip/odom']


def test_topic_filter_defaults_to_every_topic_sorted_and_names_missing_ones():
    assert playback.select_topics(TOPICS, None, clock=False) == (sorted(TOPICS), False)
    assert playback.select_topics(TOPICS, ['/wip/odom'], clock=False) == (['/wip/odom'], False)
    with pytest.raises(BagError, match=r"bag7: no topic \['/nope'\]; topics are"):
        playback.select_topics(TOPICS, ['/wip/odom', '/nope'], clock=False, where='bag7')


def test_clock_option_drops_the_recorded_clock():
    topics, dropped = playback.select_topics(TOPICS, None, clock=True)
    assert dropped and '/clock' not in topics and len(topics) == 2
    assert playback.select_topics(TOPICS, ['/wip/odom'], clock=True) == (['/wip/odom'], False)


def test_schedule_applies_offset_and_rate():
    s = playback.Schedule.of_bag(1_000_000_000, 3_000_000_000, rate=2.0, start_offset=0.5)
    assert s.start_ns == 1_500_000_000
    assert s.span_s == pytest.approx(1.5)
    assert s.due(1_500_000_000) == 0.0
    assert s.due(2_500_000_000) == pytest.approx(0.5)  # 1 s of bag time at rate 2
    assert s.elapsed_ns(2_500_000_000) == 1_000_000_000
    slow = playback.Schedule.of_bag(0, 10, rate=0.25, start_offset=0.0)
    assert slow.due(1_000_000_000) == pytest.approx(4.0)
    past = playback.Schedule.of_bag(0, 1_000_000_000, rate=1.0, start_offset=5.0)
    assert past.span_s == 0.0


@pytest.mark.parametrize('rate, offset, match', [
    (0.0, 0.0, '--rate must be > 0'), (-1.0, 0.0, '--rate must be > 0'),
    (float('nan'), 0.0, '--rate must be > 0'), (float('inf'), 0.0, '--rate must be > 0'),
    (1.0, -0.1, '--start-offset must be >= 0'), (1.0, float('nan'), '--start-offset must be'),
    (1.0, float('inf'), '--start-offset must be'),
])
def test_schedule_rejects_bad_options(rate, offset, match):
    with pytest.raises(BagError, match=match):
        playback.Schedule.of_bag(0, 1, rate, offset)


def test_sleep_is_sliced_and_zero_when_due():
    assert playback.sleep_for(10.0, 10.0) == 0.0
    assert playback.sleep_for(10.0, 11.0) == 0.0
    assert playback.sleep_for(10.0, 9.99) == pytest.approx(0.01)
    assert playback.sleep_for(10.0, 5.0) == playback.SLEEP_SLICE


def test_clock_stamps_once_per_log_time():
    clock = playback.ClockStamps()
    got = [clock.stamp(t) for t in (5, 5, 1_000_000_007, 1_000_000_007, 2_000_000_000)]
    assert got == [(0, 5), None, (1, 7), None, (2, 0)]


def test_loop_over_an_empty_window_is_an_error():
    playback.check_loop_pass(3, TOPICS, 0.0)
    with pytest.raises(BagError, match=r'--loop: no message of .* start offset 9.0 s'):
        playback.check_loop_pass(0, TOPICS, 9.0)


def test_recorder_wait_counts_clock_only_when_recorded():
    played = ['/wip/odom', '/clock']
    assert playback.recorder_topics(None, played) == ['/wip/odom']
    assert playback.recorder_topics({'topics': {'/wip/odom': {}}}, played) == ['/wip/odom']
    assert playback.recorder_topics({'topics': {'/clock': {}}}, played) == played


def test_wait_until_returns_raises_on_timeout_and_stops_on_shutdown():
    now = [0.0]

    def sleep(dt: float) -> None:
        now[0] += dt

    calls = iter([False, False, True])
    assert playback.wait_until(lambda: next(calls), 1.0, lambda: 'x', lambda: True,
                               clock=lambda: now[0], sleep=sleep) is True
    assert now[0] == pytest.approx(0.04)
    with pytest.raises(BagError, match='timed out after 1.0 s waiting for 2 subscribers'):
        playback.wait_until(lambda: False, 1.0, lambda: '2 subscribers', lambda: True,
                            clock=lambda: now[0], sleep=sleep)
    assert playback.wait_until(lambda: False, 1.0, lambda: 'x', lambda: False,
                               clock=lambda: now[0], sleep=sleep) is False


def test_progress_lines_are_throttled_by_the_fed_clock():
    out = io.StringIO()
    progress = playback.Progress(span_s=2.0, rate=1.0, period=1.0, now=100.0, stream=out)
    progress.maybe_print(100.5, 500_000_000, 10)  # too early
    progress.maybe_print(101.0, 1_000_000_000, 20)
    progress.maybe_print(101.5, 1_500_000_000, 30)  # too early again
    progress.finish(40)
    lines = out.getvalue().splitlines()
    assert lines == ['[player]     1.000 / 2.000 s bag time ( 50.0 %), 20 msgs, rate 1',
                     '[player] done: 40 messages published']
    silent = io.StringIO()
    playback.Progress(1.0, 1.0, 0.0, now=0.0, stream=silent).maybe_print(1e9, 0, 1)
    assert silent.getvalue() == ''


def test_the_done_line_says_how_far_the_player_fell_behind_its_schedule():
    out = io.StringIO()
    progress = playback.Progress(span_s=1.0, rate=1.0, period=0.0, now=0.0, stream=out)
    progress.sent(1.0, 1.005)   # 5 ms: on time
    progress.sent(2.0, 2.3305)  # 330.5 ms behind
    progress.sent(3.0, 3.020)   # 20 ms behind
    progress.finish(3)
    assert out.getvalue() == ('[player] done: 3 messages published; 2 more than 10 ms behind '
                              'schedule, at most 330 ms\n')


def test_command_line_defaults():
    args = playback.build_parser().parse_args(['bag'])
    assert (args.rate, args.loop, args.topics, args.start_offset, args.clock,
            args.qos_depth, args.wait_timeout, args.progress_period) == \
        (1.0, False, None, 0.0, False, 100, 10.0, 1.0)
    with pytest.raises(BagError, match='--qos-depth must be >= 1'):
        playback.check_qos_depth(0)


def test_pause_sleeps_its_time_or_stops_when_shut_down():
    now = [0.0]

    def sleep(dt):
        now[0] += dt
    assert playback.pause(0.5, lambda: True, clock=lambda: now[0], sleep=sleep) is True
    assert now[0] == pytest.approx(0.5)
    calls = []
    assert playback.pause(5.0, lambda: len(calls) < 3 and not calls.append(1),
                          clock=lambda: now[0], sleep=sleep) is False
    assert now[0] < 0.5 + 5.0  # stopped early


@pytest.mark.parametrize('bad', [-0.1, float('nan'), float('inf')])
def test_a_negative_or_non_finite_delay_is_refused(bad):
    with pytest.raises(BagError, match='--delay must be >= 0 s'):
        playback.check_delay(bad)
    assert playback.check_delay(0.0) == 0.0
    assert playback.build_parser().parse_args(['bag', '--delay', '1.5']).delay == 1.5


@pytest.mark.parametrize('bad', [-1.0, float('nan'), float('inf')])
def test_a_negative_or_non_finite_wait_timeout_is_refused(bad):
    with pytest.raises(BagError, match='--wait-timeout must be >= 0 s and finite'):
        playback.check_wait_timeout(bad)


def test_check_options_names_the_first_bad_option_and_passes_the_defaults():
    parser = playback.build_parser()
    playback.check_options(parser.parse_args(['bag']), 0, 10)  # the defaults are fine
    for argv, match in ((['--rate', '-2'], '--rate'), (['--delay', 'nan'], '--delay'),
                        (['--start-offset', '-1'], '--start-offset'),
                        (['--qos-depth', '0'], '--qos-depth'),
                        (['--wait-timeout', '-1'], '--wait-timeout')):
        with pytest.raises(BagError, match=match):
            playback.check_options(parser.parse_args(['bag', *argv]), 0, 10)
