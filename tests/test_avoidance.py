"""The fastest lap around the opponents (racepaper.avoidance), on a coarse grid of l_shape."""

from pathlib import Path

import numpy as np
import pytest

from racepaper.avoidance import AvoidanceOCP, AvoidanceParams, check_cases, main
from racepaper.ocp import OCPParams, min_lap_time
from racepaper.track import Track

DS = 0.1
DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="module")
def lshape():
    track = Track.from_name("l_shape")
    lap = min_lap_time(track, OCPParams(ds=DS))
    assert lap.success
    return track, lap


@pytest.fixture(scope="module")
def problems(lshape):
    track, lap = lshape
    return {m: AvoidanceOCP(track, lap.trajectory, AvoidanceParams(ds=DS, margin=m,
                                                                   max_opponents=2))
            for m in (0.0, 0.15)}


def _parked(lap, s0=10.0):
    """A car standing on the minimum-lap-time lap at ``s0``."""
    traj = lap.trajectory
    return np.array([[s0, float(np.interp(s0, traj.s, traj.ey)), 0.0]])


def test_without_opponents_it_is_the_open_lap(lshape, problems):
    # the periodic lap is feasible here (same grid, dynamics and start): the free-ended lap
    # can only be as fast or faster, and not by more than its last metres' freedom
    _, lap = lshape
    res = problems[0.0].solve(np.zeros((0, 3)))
    assert res.success and res.sides == () and len(res.starts) == 1
    assert lap.lap_time - 0.05 <= res.lap_time <= lap.lap_time + 1e-3
    assert list(res.trajectory.columns) == ["s", "t", "vx", "vy", "wz", "epsi", "ey", "a",
                                            "delta"]
    assert res.trajectory["t"].iloc[-1] == pytest.approx(res.lap_time, abs=1e-9)


def test_a_parked_car_on_the_racing_line_is_driven_around(lshape, problems):
    track, lap = lshape
    opp = _parked(lap)
    open_lap = problems[0.0].solve(np.zeros((0, 3))).lap_time
    laps = {}
    for margin, ocp in problems.items():
        res = ocp.solve(opp)
        assert res.success, res.starts
        assert len(res.starts) == 2                  # one start per side
        traj = res.trajectory
        shape = (((traj.s - opp[0, 0]) / (0.4 + margin)) ** 4
                 + ((traj.ey - opp[0, 1]) / (0.2 + margin)) ** 4)
        assert shape.min() >= 1.0 - 1e-4             # outside the car at every grid point
        assert res.clearance == pytest.approx(shape.min(), abs=1e-9)
        assert np.abs(traj.ey).max() <= track.half_width - 0.2 + 1e-6
        assert res.lap_time > open_lap + 0.01        # the detour costs time
        laps[margin] = res.lap_time
    assert laps[0.15] > laps[0.0] + 0.01             # the wider car costs more


def test_a_car_never_reached_costs_nothing(problems):
    # far ahead and as fast as the car's top speed: no constraint is ever active
    free = problems[0.0].solve(np.zeros((0, 3)))
    res = problems[0.0].solve(np.array([[15.0, 0.0, 6.0]]))
    assert res.success
    assert res.lap_time == pytest.approx(free.lap_time, abs=1e-4)


@pytest.mark.parametrize("opponents, message", [
    (np.zeros((3, 3)), "at most 2"),
    (np.zeros(3), "rows"),
    (np.array([[1.0, 0.0, -1.0]]), "speeds"),
    (np.array([[np.nan, 0.0, 1.0]]), "finite"),
])
def test_bad_opponents_are_refused(problems, opponents, message):
    with pytest.raises(ValueError, match=message):
        problems[0.0].solve(opponents)


def test_bad_settings_are_refused(lshape):
    track, lap = lshape
    with pytest.raises(ValueError, match="margin=-0.1"):
        AvoidanceParams(margin=-0.1)
    with pytest.raises(ValueError, match="exponent=3"):
        AvoidanceParams(exponent=3)
    with pytest.raises(ValueError, match="'t'"):
        AvoidanceOCP(track, lap.trajectory.drop(columns="t"))
    with pytest.raises(ValueError, match="leaves no track"):
        AvoidanceOCP(track, lap.trajectory, AvoidanceParams(ey_margin=1.0))


@pytest.mark.skipif(not (DATA / "l_shape" / "ocp.csv").is_file(), reason="needs make data")
def test_the_command_refuses_a_case_out_of_range(capsys):
    with pytest.raises(SystemExit):
        main(["--seed", "7", "--per-cell", "1", "--counts", "2", "--cases", "99",
              "--data-dir", str(DATA)])
    assert "--cases [99] not in 0..3" in capsys.readouterr().err


@pytest.mark.skipif(not (DATA / "l_shape" / "ocp.csv").is_file(), reason="needs make data")
def test_check_cases_judges_a_table_iii_case_by_the_bounds_definitions():
    from racepaper.cases import table2_cases, table3_cases
    case = table3_cases(1, 7, counts=(1,), bins=((0.0, 0.4),), track="l_shape",
                        data_dir=DATA)
    rows = check_cases(case, DATA, AvoidanceParams(ds=DS, max_opponents=1), progress=None)
    assert len(rows) == 1
    row = rows.iloc[0]
    # a car at 0-0.4 m/s on l_shape: the bound passes it, and so does the lap around it,
    # within a few tenths of the open lap
    assert row.bound_success and row.avoid_success and row.status == "Solve_Succeeded"
    assert row.unobstructed_lap < row.avoid_lap < row.unobstructed_lap + 0.5
    assert row.sides in ("+1", "-1")
    with pytest.raises(ValueError, match="stop='lap'"):
        check_cases(table2_cases(1, 7, track="l_shape", data_dir=DATA)[:1], DATA)
