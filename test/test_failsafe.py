"""The fail-safe output contract (fivesix_tracking.failsafe): states, admission, growth."""

import math
from dataclasses import dataclass

import pytest
from hypothesis import given, settings, strategies as st

from fivesix_tracking.failsafe import (Admission, FailSafe, FailSafeConfig, FailSafeConfigError, State,
                                       check_envelope_params, grown)

NS = 1_000_000_000


def fs(**kw) -> FailSafe:
    return FailSafe(FailSafeConfig(**kw))


def test_starting_until_the_first_output_then_tracking():
    f = fs()
    assert f.state(0, 0.0) is State.STARTING
    s = f.status(0, 0.0)
    assert s["state"] == "starting" and s["envelope_valid"] is False and s["data_age_s"] is None
    assert f.admit(10 * NS, 10 * NS + NS // 10, 1.0) is Admission.ACCEPT
    f.output(10 * NS, person=True)
    assert f.state(10 * NS + NS // 5, 1.1) is State.TRACKING
    s = f.status(10 * NS + NS // 5, 1.1)
    assert s["envelope_valid"] is True and s["level"] == "ok" and s["data_age_s"] == pytest.approx(0.2)


def test_no_person_only_from_a_fresh_cloud():
    f = fs()
    f.admit(5 * NS, 5 * NS, 0.0)
    f.output(5 * NS, person=False)
    assert f.state(5 * NS + NS // 10, 0.1) is State.NO_PERSON
    # the same "nobody" output, once old, is no longer a licence to clear: stale, then lost
    assert f.state(5 * NS + 7 * NS // 10, 0.4) is State.STALE
    assert f.state(5 * NS + 3 * NS, 0.5) is State.INPUT_LOST


def test_untrusted_track_is_unsure_and_still_valid():
    f = fs()
    f.admit(NS, NS, 0.0)
    f.output(NS, person=True, trusted=False)
    s = f.status(NS, 0.0)
    assert s["state"] == "unsure" and s["level"] == "warn" and s["envelope_valid"] is True


def test_silence_makes_input_lost_invalid_at_error():
    f = fs(input_timeout=1.0, stale_after=0.5, max_age=2.0)
    f.admit(NS, NS, 100.0)
    f.output(NS, person=True)
    # wall silence beyond input_timeout, whatever the node clock says (sim time stopped with a bag)
    s = f.status(NS, 101.5)
    assert s["state"] == "input_lost" and s["level"] == "error" and s["envelope_valid"] is False


def test_stale_grows_the_envelope_with_age():
    f = fs(max_speed=1.6, stale_after=0.5, max_growth=3.0)
    f.admit(NS, NS, 0.0)
    f.output(NS, person=True)
    now = NS + int(0.8 * NS)
    assert f.state(now, 0.3) is State.STALE
    assert f.growth_m(now, latency_s=0.1) == pytest.approx(1.6 * 0.7)
    assert f.growth_m(NS + 100 * NS) == pytest.approx(3.0)  # capped


def test_old_data_is_dropped_and_counted_never_a_restart():
    f = fs(max_age=2.0)
    assert f.admit(10 * NS, 10 * NS, 0.0) is Admission.ACCEPT
    # a link comes back and replays clouds up to 2 s back, now 5 s old: dropped, no reset
    assert f.admit(8 * NS, 15 * NS, 5.0) is Admission.TOO_OLD
    assert f.counters.too_old == 1 and f.counters.restarts == 0
    # a bag on another clock: year-old stamps never make an output
    assert f.admit(1, 15 * NS, 5.1) is Admission.TOO_OLD


def test_fresh_stamps_going_back_are_a_restart():
    f = fs()
    assert f.admit(100 * NS, 100 * NS, 0.0) is Admission.ACCEPT
    # a bag loop on sim time: the clock went back with the stamps
    assert f.admit(3 * NS, 3 * NS + NS // 20, 0.1) is Admission.RESTART
    assert f.admit(3 * NS + NS // 30, 3 * NS + NS // 10, 0.2) is Admission.ACCEPT
    assert f.admit(3 * NS, 3 * NS + NS // 10, 0.2) is Admission.OUT_OF_ORDER


def test_replayed_data_going_back_is_no_restart():
    f = fs(stale_after=0.5)
    assert f.admit(10 * NS, 10 * NS + NS // 10, 0.0) is Admission.ACCEPT
    # a link comes back: a writer's queued cloud from 1.2 s before the last one, 1.3 s old now
    assert f.admit(8 * NS + 8 * NS // 10, 10 * NS + NS // 10, 0.1) is Admission.REPLAYED
    assert f.counters.replayed == 1 and f.counters.restarts == 0 and f.last_stamp_ns == 10 * NS
    assert f.status(10 * NS + NS // 10, 0.1)["dropped_replayed"] == 1


def test_stamps_from_the_future_are_dropped():
    f = fs(max_future=0.5)
    assert f.admit(10 * NS, 9 * NS, 0.0) is Admission.FROM_FUTURE
    assert f.admit(10 * NS, 10 * NS - NS // 10, 0.0) is Admission.ACCEPT  # within the tolerance


def test_inputs_that_cannot_be_used_end_in_input_lost():
    f = fs(input_timeout=1.0)
    f.admit(1, 1000 * NS, 0.0)  # too old: nothing output
    assert f.state(1000 * NS, 0.5) is State.STARTING
    assert f.state(1000 * NS, 1.5) is State.INPUT_LOST


def test_seq_counts_every_status():
    f = fs()
    assert [f.status(0, 0.0)["seq"] for _ in range(3)] == [1, 2, 3]


@pytest.mark.parametrize("bad", [dict(max_speed=0.0), dict(max_speed=-1.0), dict(max_age=0.0),
                                 dict(input_timeout=math.nan), dict(stale_after=3.0, max_age=2.0),
                                 dict(max_future=-0.1)])
def test_settings_that_defeat_the_envelope_are_refused(bad):
    with pytest.raises(FailSafeConfigError) as e:
        FailSafeConfig(**bad)
    assert list(bad)[0] in str(e.value)


def test_check_envelope_params_names_each_problem():
    assert check_envelope_params({"max_speed": 1.6, "envelope_body_margin": 0.0}) == []
    got = check_envelope_params({"max_speed": 0.0, "envelope_body_margin": -0.01, "envelope_k_sigma": "x"})
    assert len(got) == 3 and "'max_speed'" in got[0] and "envelope_body_margin" in " ".join(got)


@dataclass(frozen=True)
class _Cap:
    name: str
    radius: float


def test_grown_adds_to_every_radius():
    out = grown([_Cap("a", 0.1), _Cap("b", 0.2)], 0.05)
    assert [c.radius for c in out] == pytest.approx([0.15, 0.25]) and out[0].name == "a"


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(-3 * NS, 3 * NS), st.integers(0, 3 * NS), st.booleans(),
                          st.floats(0.0, 2.0)), min_size=1, max_size=40))
def test_invariants_over_any_event_sequence(events):
    """Whatever arrives: an accepted input is never older than max_age nor out of order; the
    envelope is valid only with an output younger than max_age; only a fresh output clears."""
    f = fs()
    now = 10 * NS
    wall = 0.0
    for dstamp, dt, person, dwall in events:
        now += dt
        wall += dwall
        stamp = now - dstamp
        prev = f.last_stamp_ns
        a = f.admit(stamp, now, wall)
        if a is Admission.RESTART:
            assert (now - stamp) / NS <= f.config.stale_after
        if a in (Admission.ACCEPT, Admission.RESTART):
            assert (now - stamp) / NS <= f.config.max_age
            if a is Admission.ACCEPT and prev is not None:
                assert stamp > prev
            f.output(stamp, person)
        s = f.status(now, wall)
        if s["envelope_valid"]:
            assert s["data_age_s"] is not None and s["data_age_s"] <= f.config.max_age + 1e-9
        if s["state"] == "no_person":
            assert s["data_age_s"] <= f.config.stale_after + 1e-9


def test_no_age_judged_before_the_clock_starts():
    """Sim time before the first /clock reads 0: a bag's first clouds are not 'from the future'."""
    f = fs()
    assert f.admit(1_767_225_600 * NS, 0, 0.0) is Admission.ACCEPT
