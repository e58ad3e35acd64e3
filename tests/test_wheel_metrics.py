"""The reaction wheels' metrics and the held base's (``analysis.metrics.WHEEL_METRICS``) against
computations from other logged arrays than the ones ``summarize`` reads: the wheels' speeds
from the plant's state (``v`` by its names), their torque from the commanded torque plus the
injected noise, the time at a limit from the commanded torque, the base's Euler angles from the
state's quaternion through scipy. And the columns: a campaign without wheels keeps its own."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ffsat_drake.analysis.metrics import METRICS, WHEEL_METRICS, metrics_of, summarize
from ffsat_drake.campaigns.plan import Campaign, plan
from ffsat_drake.campaigns.report import campaign_statistics
from ffsat_drake.campaigns.store import RUN_COLUMNS, campaign_columns, row_of, run_columns
from ffsat_drake.config import load_scenarios
from ffsat_drake.simulation import simulate

STEADY = 0.6  # the scenarios' steady_fraction (the paper's last 40 %)


@functools.cache
def _run(scenario_id: int, *, max_torque: float | None = None, duration: float = 1.0) -> dict:
    """``--robot paper_wheels`` scenario ``scenario_id`` for ``duration`` s, its wheels' torque
    limit replaced by ``max_torque`` if given."""
    scenario = load_scenarios(robot="paper_wheels")[scenario_id]
    if max_torque is not None:
        wheels = dataclasses.replace(scenario.reaction_wheels, max_torque=max_torque)
        scenario = dataclasses.replace(scenario, reaction_wheels=wheels)
    return simulate(dataclasses.replace(scenario, duration=duration))


def _columns(names, prefix: str) -> list[int]:
    return [i for i, name in enumerate(names) if str(name).startswith(prefix)]


def _euler_from_quaternion(r: dict) -> np.ndarray:
    """The base's paper Euler angles R = Rot(X, α) Rot(Y, β) Rot(Z, γ) (intrinsic X-Y-Z) from the
    logged state's quaternion (w, x, y, z), by scipy, unwrapped (K x 3, rad)."""
    q = r["q"][:, _columns(r["q_names"], "base_q")]
    assert q.shape[1] == 4
    euler = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("XYZ")
    return np.unwrap(euler, axis=0)


def test_the_wheel_metrics_match_the_state_and_the_commanded_torque():
    """Scenario 6 (large state and torque noise) for 1 s, no limit met: the peak wheel speed is
    the peak of the wheel joints' velocities in the plant's state; the peak torque is that of
    u_cmd + the torque noise on the wheels' actuators (the applied torque where no limit acts:
    exact); no time at a limit; the base's largest Euler angle change and its steady RMS are
    scipy's from the quaternion (to 1e-12 rad: both are exact conversions of one state)."""
    r = _run(6)
    m = summarize(r, steady_fraction=STEADY)
    assert set(m) == set(METRICS) | set(WHEEL_METRICS)
    wheels = _columns(r["v_names"], "wheel_")
    assert len(wheels) == 3
    assert m["max_wheel_speed"] == np.abs(r["v"][:, wheels]).max()
    actuators = _columns(r["joint_names"], "wheel_")
    assert not r["wheel_at_limit"].any() and m["wheel_limit_time"] == 0.0
    commanded = r["u_cmd"][:, actuators] + r["noise_u"][:, actuators]
    assert m["max_wheel_torque"] == pytest.approx(np.abs(commanded).max(), rel=1e-14)
    assert np.abs(r["noise_u"][:, actuators]).max() > 0  # the noise is in it
    euler = _euler_from_quaternion(r) - _euler_from_quaternion(r)[0]
    steady = r["t"] >= STEADY * r["t"][-1]
    expected_max = np.abs(euler).max()
    expected_rms = np.sqrt(np.mean(np.sum(euler[steady] ** 2, axis=1)))
    assert expected_max > 1e-9  # the noise turns the base a little
    assert np.radians(m["max_base_attitude"]) == pytest.approx(expected_max, abs=1e-12)
    assert np.radians(m["rms_base_attitude_steady"]) == pytest.approx(expected_rms, abs=1e-12)


def test_a_saturated_start_is_timed_from_the_commanded_torque():
    """Scenario 0 with the wheels limited to 5 N m (the start asks ~12 N m of the z wheel): the
    peak applied torque is the limit itself, and the time at a limit is the time the commanded
    wheel torque exceeds it (noiseless: u_cmd is what reaches the limit), to one log period."""
    limit = 5.0
    r = _run(0, max_torque=limit)
    m = summarize(r, steady_fraction=STEADY)
    actuators = _columns(r["joint_names"], "wheel_")
    over = (np.abs(r["u_cmd"][:, actuators]) > limit).any(axis=1)
    dt = np.diff(r["t"])
    assert over[0] and over.sum() > 2  # a real saturation, over several samples
    assert m["max_wheel_torque"] == pytest.approx(limit, rel=1e-12)
    assert m["wheel_limit_time"] == pytest.approx(np.sum(dt[over[:-1]]), abs=dt.max())
    assert m["wheel_limit_time"] > 0


def test_a_run_without_wheels_has_none_of_their_metrics():
    r = simulate(dataclasses.replace(load_scenarios()[0], duration=0.2))
    assert list(summarize(r, steady_fraction=STEADY)) == list(METRICS)
    assert metrics_of(wheels=False) == METRICS


def _report(run) -> dict:
    metrics = metrics_of(wheels=bool(run.scenario.reaction_wheels.axes))
    values = {m: (1.0 + run.seed_index) * (2.0 if m in WHEEL_METRICS else 1.0) for m in metrics}
    return {"status": "ok", "metrics": values, "error": "", "wall_time": 1.0, "cpu_time": 1.0,
            "worker": "fake:1"}  # fmt: skip


def test_only_a_campaign_with_wheels_has_their_columns_and_statistics():
    """The paper's robot: campaign.csv and statistics.csv as before the wheels (the shipped
    studies resume and report the same); paper_wheels: the wheel metrics after the others, in
    the rows and in the statistics (their mean from the rows)."""
    free = plan(Campaign(scenarios=[0, 4], seeds=2))
    assert campaign_columns(free) == RUN_COLUMNS == run_columns()
    rows = [row_of(run, _report(run)) for run in free]
    assert all(not set(WHEEL_METRICS) & set(row) for row in rows)
    assert {s["metric"] for s in campaign_statistics(free, rows)} == set(METRICS)

    held = plan(Campaign(scenarios=[0, 4], seeds=2, robot="paper_wheels"))
    columns = campaign_columns(held)
    at = columns.index(list(METRICS)[-1]) + 1
    assert columns[at : at + len(WHEEL_METRICS)] == list(WHEEL_METRICS)
    assert [c for c in columns if c not in WHEEL_METRICS] == RUN_COLUMNS
    rows = [row_of(run, _report(run)) for run in held]
    assert all(list(row) == columns for row in rows)
    stats = campaign_statistics(held, rows)
    wheel_stats = [s for s in stats if s["metric"] in WHEEL_METRICS]
    assert len(wheel_stats) == 2 * len(WHEEL_METRICS)  # per scenario
    assert all(s["mean"] == 3.0 and s["count"] == 2 for s in wheel_stats)  # (2 + 4) / 2
