import json

import pytest

from dqnlib.schedules import (
    Constant,
    Exponential,
    Floor,
    Linear,
    Piecewise,
    Schedule,
    schedule_from_dict,
)


def test_constant():
    assert Constant(0.3)(0) == 0.3
    assert Constant(0.3)(10**9) == 0.3


def test_linear_endpoints_mid_and_begin():
    s = Linear(1.0, 0.1, duration=100, begin=10)
    assert s(0) == 1.0
    assert s(10) == 1.0
    assert s(60) == pytest.approx(0.55)
    assert s(109) == pytest.approx(0.109)
    assert s(110) == pytest.approx(0.1)
    assert s(10_000) == pytest.approx(0.1)


def test_linear_increasing():
    s = Linear(0.4, 1.0, duration=4)
    assert [s(i) for i in range(6)] == pytest.approx([0.4, 0.55, 0.7, 0.85, 1.0, 1.0])


def test_exponential_decays_to_floor():
    s = Exponential(1.0, 0.1, decay=0.5)
    assert [s(i) for i in range(5)] == pytest.approx([1.0, 0.5, 0.25, 0.125, 0.1])
    assert s(1000) == pytest.approx(0.1)


def test_piecewise_interpolates_and_clamps():
    s = Piecewise([(0, 1.0), (10, 0.5), (30, 0.0)])
    assert s(-5) == 1.0
    assert s(5) == pytest.approx(0.75)
    assert s(10) == pytest.approx(0.5)
    assert s(20) == pytest.approx(0.25)
    assert s(30) == 0.0
    assert s(100) == 0.0
    assert Piecewise([(5, 2.0)])(0) == 2.0


def test_floor():
    s = Floor(Linear(1.0, 0.0, duration=10), floor=0.2)
    assert s(5) == pytest.approx(0.5)
    assert s(9) == pytest.approx(0.2)
    assert s(100) == pytest.approx(0.2)


ALL = [
    Constant(0.5),
    Linear(1.0, 0.05, 1000, begin=50),
    Exponential(1.0, 0.01, 0.999),
    Piecewise([(0, 1.0), (100, 0.1), (200, 0.0)]),
    Floor(Exponential(1.0, 0.0, 0.9), 0.05),
]


@pytest.mark.parametrize("schedule", ALL, ids=lambda s: type(s).__name__)
def test_dict_round_trip_through_json(schedule):
    assert isinstance(schedule, Schedule)
    rebuilt = schedule_from_dict(json.loads(json.dumps(schedule.to_dict())))
    assert rebuilt == schedule
    assert [rebuilt(i) for i in (0, 7, 150, 5000)] == [schedule(i) for i in (0, 7, 150, 5000)]


def test_from_dict_example():
    s = schedule_from_dict({"type": "linear", "start": 1.0, "end": 0.0, "duration": 4})
    assert s == Linear(1.0, 0.0, 4)


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: Linear(1.0, 0.0, 0), "duration"),
        (lambda: Linear(1.0, 0.0, 10, begin=-1), "begin"),
        (lambda: Linear(float("nan"), 0.0, 10), "start"),
        (lambda: Exponential(1.0, 0.1, 0.0), "decay"),
        (lambda: Exponential(1.0, 0.1, 1.5), "decay"),
        (lambda: Exponential(0.1, 1.0, 0.5), "end"),
        (lambda: Piecewise([]), "points"),
        (lambda: Piecewise([(10, 1.0), (5, 0.0)]), "points"),
        (lambda: Piecewise([(0, 1.0), (0, 0.0)]), "points"),
        (lambda: schedule_from_dict({"type": "cosine"}), "type"),
        (lambda: schedule_from_dict({"value": 1.0}), "type"),
        (lambda: schedule_from_dict({"type": "constant", "value": 1.0, "x": 2}), "x"),
        (lambda: schedule_from_dict({"type": "linear", "start": 1.0}), "linear"),
    ],
)
def test_bad_arguments_rejected(make, name):
    with pytest.raises(ValueError, match=name):
        make()


def test_floor_needs_a_callable():
    with pytest.raises(TypeError, match="schedule"):
        Floor(0.5, 0.1)
