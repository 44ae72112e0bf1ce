"""Tests of the replay_bag command line without ROS: options, start-up note, output lines."""

from __future__ import annotations

import doctest

import pytest

from ca_tuner.cli import replay_bag
from ca_tuner.cli.replay_bag import build_parser, commands_note, error_line, summary_line
from ca_tuner.errors import BagError


def test_doctests() -> None:
    assert doctest.testmod(replay_bag).failed == 0


def test_defaults_and_options() -> None:
    args = build_parser().parse_args(['run'])
    assert (args.bag, args.topics, args.rate, args.namespace, args.loop, args.start_offset,
            args.keep_stamps, args.wait_subscribers, args.publish_commands) == (
        'run', 'setpoint', 1.0, None, False, 0.0, False, 5.0, False)
    args = build_parser().parse_args(['run', '--topics', 'both', '--rate', '2.5', '--loop',
                                      '--start-offset', '0.2', '--keep-stamps',
                                      '--wait-subscribers', '0', '--publish-commands',
                                      '--namespace', '/rec'])
    assert (args.topics, args.rate, args.loop, args.start_offset, args.keep_stamps,
            args.wait_subscribers, args.publish_commands, args.namespace) == (
        'both', 2.5, True, 0.2, True, 0.0, True, '/rec')


@pytest.mark.parametrize(('argv', 'says'), [
    (['run', '--rate', '0'], "rate must be a finite factor > 0, got '0'"),
    (['run', '--rate', 'nan'], "rate must be a finite factor > 0, got 'nan'"),
    (['run', '--start-offset', '-1'], "must be a time >= 0 s, got '-1'"),
    (['run', '--wait-subscribers', 'inf'], "must be a time >= 0 s, got 'inf'"),
    (['run', '--topics', 'commands'], "invalid choice: 'commands'"),
    ([], 'the following arguments are required: BAG'),
])
def test_bad_options_exit_2_naming_the_value(argv: list[str], says: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith('usage: replay_bag') and says in err, err


def test_commands_note() -> None:
    """A warning naming the count and topic when asked to publish, else an info if the bag
    has commands, else nothing."""
    plan = [(0, 'setpoint', 1), (0, 'valve_command', 2), (5, 'valve_command', 3)]
    assert commands_note(plan, True, '/axis/valve_command') == (
        'publish_commands is true: publishing 2 recorded valve command(s) on '
        '/axis/valve_command; they drive the valve of any axis listening there')
    assert commands_note(plan, False, '/x') == (
        'not publishing the 2 recorded valve command(s) of the bag (publish_commands is false)')
    assert commands_note(plan[:1], False, '/x') is None


def test_error_and_summary_lines() -> None:
    err = BagError("bag 'b' has no messages\n  on /setpoint")
    assert error_line('b', err) == "replay_bag: error: b: bag 'b' has no messages on /setpoint"
    assert summary_line({'setpoint': 3, 'state': 2}, 4, True, 'b', 1.23456, 0.5) == (
        'replay_bag: stopped: published 5 message(s) (setpoint 3, state 2) from b in 1.235 s '
        'wall (rate 0.5, 4 full pass(es))')
    assert summary_line({'setpoint': 0}, 0, False, 'b', 0.0, 1.0).startswith(
        'replay_bag: stopped: published 0 message(s) (setpoint 0)')
