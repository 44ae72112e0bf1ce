"""call_until_answered: a lost answer is recovered by sending again; only the latest counts."""

from __future__ import annotations

import pytest

from pneu_util.resend import NoAnswer, call_until_answered


class _Future:
    def __init__(self, value: object = None) -> None:
        self.value = value
        self.answered = False

    def done(self) -> bool:
        return self.answered

    def result(self) -> object:
        return self.value


def test_answer_of_first_request_is_returned_without_resend() -> None:
    sent: list[_Future] = []

    def request() -> _Future:
        f = _Future('first')
        f.answered = True
        sent.append(f)
        return f

    assert call_until_answered(request, 1.0, 'x', resend_s=0.05) == 'first'
    assert len(sent) == 1


def test_lost_answer_is_recovered_by_sending_again() -> None:
    sent: list[_Future] = []
    notes: list[str] = []

    def request() -> _Future:
        f = _Future(len(sent))
        f.answered = len(sent) >= 2          # the first two answers are lost
        sent.append(f)
        return f

    assert call_until_answered(request, 5.0, 'get_parameters', resend_s=0.02,
                               on_resend=notes.append) == 2
    assert len(sent) == 3
    assert len(notes) == 2 and 'get_parameters' in notes[0]


def test_late_answer_to_an_earlier_request_does_not_count() -> None:
    sent: list[_Future] = []

    def request() -> _Future:
        if sent:                              # the earlier answer arrives after the resend
            sent[0].answered = True
        f = _Future(f'answer {len(sent)}')
        sent.append(f)
        f.answered = len(sent) == 3
        return f

    assert call_until_answered(request, 5.0, 'plant reset', resend_s=0.02) == 'answer 2'


def test_no_answer_names_the_call_and_the_sends() -> None:
    with pytest.raises(NoAnswer, match=r'plant reset: no answer within 0.1 s \(\d+ request'):
        call_until_answered(_Future, 0.1, 'plant reset', resend_s=0.03)


def test_bad_timeouts_are_refused() -> None:
    with pytest.raises(ValueError, match='resend_s'):
        call_until_answered(_Future, 1.0, 'x', resend_s=0.0)
