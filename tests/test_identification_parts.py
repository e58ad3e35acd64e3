"""The identification as a scenario field and part (``Scenario.identification``,
``identification_parts``) and the controller's new model (``payload.known: identified``): the
noiseless estimate through ``simulate()``, the refusals through the command line, the model
read back from the controller's and the Kalman filter's own plant contexts against the logged
estimate, the tracking after the window against the closed form of ë + Kd ė + Kp e = 0, the
held and excited reference, and the run keys of the scenarios without the new fields."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ffsat_drake.run as R
from ffsat_drake.builders import payload_frame
from ffsat_drake.campaigns.plan import run_key
from ffsat_drake.config import (
    IoDecoupling,
    Kalman,
    Momentum,
    Payload,
    load_scenarios,
    scenario_to_dict,
    validate,
    without_neutral,
)
from ffsat_drake.excitation import JointExcitation
from ffsat_drake.identification import payload_parameters
from ffsat_drake.simulation import build_diagram, make_simulator, simulate
from ffsat_drake.trajectory import CircleTrajectorySource

#: The issue's object: 25 % of the base's 35 kg, held 5 cm out from the end effector.
OBJECT = Payload(mass=8.75, inertia=[0.05, 0.05, 0.05], offset=[0.05, 0.0, 0.0], known=False)
KP, KD = 10.0, 50.0


def _scenario(paper, *, known=False, window=2.0, duration=None, **changes):
    """Scenario 0 (no noise) holding OBJECT, identified over [0, window] while the reference is
    held, the circle starting at the window's end."""
    return validate(
        dataclasses.replace(
            paper[0],
            duration=duration or window + 0.2,
            payload=dataclasses.replace(OBJECT, known=known),
            identification=Momentum(start=0.0, duration=window, excitation=0.05),
            trajectory_start=window,
            **changes,
        )
    )


def _truth() -> np.ndarray:
    return payload_parameters(mass=OBJECT.mass, inertia=OBJECT.inertia, offset=OBJECT.offset)


def test_noiseless_run_identifies_the_payload_to_1e6(paper):
    """Without noise the momentum equation is exact up to the integrator (its momentum drift,
    1e-10 N m s over a run): the estimate at the window's end is the true π within 1e-6 of |π|
    (measured 9e-10 over 10 s, 2 s here), every parameter, the zero ones included."""
    r = simulate(_scenario(paper))
    np.testing.assert_array_equal(r["payload_parameters"], _truth())
    estimate = r["payload_estimate"]
    assert estimate.shape == (len(r["t"]), 10) and r["payload_variance"].shape == estimate.shape
    error = np.abs(estimate[-1] - _truth())
    assert error.max() <= 1e-6 * np.linalg.norm(_truth()), error
    # Unobservable at the start (the robot at rest: Y = 0): NaN, not a guess.
    assert np.isnan(estimate[0]).all()


def _model_parameters(plant, plant_context, frame, base) -> np.ndarray:
    """π of what a model context holds at ``frame``'s body beyond its mass properties ``base``
    (M_BBo_B), read back through Drake: (M − M0) shifted back to F's origin, in F."""
    body = plant.GetFrameByName(frame).body()
    M = body.CalcSpatialInertiaInBodyFrame(plant_context)
    X_BF = plant.GetFrameByName(frame).GetFixedPoseInBodyFrame()
    m = M.get_mass() - base.get_mass()
    if m == 0:
        return np.zeros(10)
    h_B = M.get_mass() * M.get_com() - base.get_mass() * base.get_com()  # first moments, in B
    I_B = (
        M.CalcRotationalInertia().CopyToFullMatrix3()
        - base.CalcRotationalInertia().CopyToFullMatrix3()
    )
    R, p = X_BF.rotation().matrix(), X_BF.translation()
    # About Bo in B -> about Fo in F: I_Fo = I_Bo + (shift by p of a body of mass m, moment h).
    c = h_B / m
    shift = lambda r: np.dot(r, r) * np.eye(3) - np.outer(r, r)  # noqa: E731
    I_cm = I_B - m * shift(c)
    I_Fo = R.T @ (I_cm + m * shift(c - p)) @ R
    h_F = R.T @ (h_B - m * p)
    return np.concatenate([[m], h_F, np.diag(I_Fo), [I_Fo[0, 1], I_Fo[0, 2], I_Fo[1, 2]]])


def test_the_controllers_and_the_filters_model_become_the_estimate(paper):
    """``known: identified``: before the window ends the controller's and the Kalman filter's
    plant contexts hold no payload (as known: false); from the first tick after it, the logged
    estimate (read back from those contexts through Drake's mass properties, within 1e-9 of
    |π|: the round trip's rounding). The model is a function of the root context: a clone of
    the context at the end gives the controller the same model."""
    scenario = _scenario(paper, known="identified", compensation=Kalman())
    built = build_diagram(scenario)
    simulator = make_simulator(built, scenario)
    simulator.Initialize()
    root = simulator.get_mutable_context()
    controller, kalman = built.controller, built.diagram.GetSubsystemByName("compensation")
    frame, plant = payload_frame(scenario), controller._plant
    base = (
        plant.GetFrameByName(frame)
        .body()
        .CalcSpatialInertiaInBodyFrame(plant.CreateDefaultContext())
    )

    def models(context):
        workspace = controller._workspace_cache.Eval(controller.GetMyContextFromRoot(context))
        return [
            _model_parameters(plant, workspace.plant_context, frame, base),
            _model_parameters(kalman._plant, kalman._plant_context, frame, base),
        ]

    simulator.AdvanceTo(1.9)
    for model in models(root):
        np.testing.assert_array_equal(model, np.zeros(10))
    simulator.AdvanceTo(2.1)
    estimator = built.diagram.GetSubsystemByName("payload_estimator")
    estimate = estimator.get_payload_estimate_output_port().Eval(
        estimator.GetMyContextFromRoot(root)
    )
    for model in models(root):
        np.testing.assert_allclose(model, estimate, rtol=0, atol=1e-9 * np.linalg.norm(estimate))
    np.testing.assert_allclose(estimate, _truth(), rtol=0, atol=1e-6 * np.linalg.norm(_truth()))
    clone = root.Clone()
    np.testing.assert_array_equal(models(clone)[0], models(root)[0])


def _closed_form_deviation(r, t0: float) -> float:
    """max |e(t) − e_exact(t)| for t >= t0, e_exact solving ë + Kd ė + Kp e = 0 from the run's
    e(t0), ė(t0) (per axis: z(t) = exp(A (t − t0)) z(t0) by eigen-decomposition)."""
    A = np.array([[0.0, 1.0], [-KP, -KD]])
    lam, V = np.linalg.eig(A)
    k0 = int(np.searchsorted(r["t"], t0))
    t, e, e_dot = r["t"][k0:] - r["t"][k0], r["e"][k0:], r["e_dot"][k0:]
    worst = 0.0
    for axis in range(e.shape[1]):
        c = np.linalg.solve(V, [e[0, axis], e_dot[0, axis]])
        exact = np.real((V[0] * c) @ np.exp(np.outer(lam, t)))
        worst = max(worst, np.abs(e[:, axis] - exact).max())
    return worst


@pytest.mark.slow  # three runs of the continuous law: ~40 s
def test_identified_model_tracks_as_a_known_payload_after_the_window(paper):
    """The continuous law (exact feedback linearisation, as ``test_payload``): once its model
    holds the estimate (within 1e-9 of the truth without noise), the error after the window
    follows the closed form from its own state as closely as with the payload known from the
    start (both within 1e-6 m over the 1.5 s after it: the integrator's error, as the exact model
    in ``test_payload``); still unknown, it leaves it by orders of magnitude more."""
    law = IoDecoupling(mode="continuous")
    runs = {
        known: simulate(_scenario(paper, known=known, window=1.0, duration=2.5, controller=law))
        for known in ("identified", True, False)
    }
    deviation = {k: _closed_form_deviation(r, 1.01) for k, r in runs.items()}
    assert deviation["identified"] < 1e-6 and deviation[True] < 1e-6, deviation
    assert deviation[False] > 1e3 * deviation["identified"], deviation


def test_excited_reference_is_held_then_delayed_and_carries_the_excitation():
    """``ExcitedTrajectorySource`` against its definition, in numpy: before ``start`` the circle's
    y_d(0) at rest plus J* (Δq, Δq̇, Δq̈); after it y_d(t − start); its port equals
    ``evaluate``; and ẏ_d, ÿ_d are the derivatives of y_d (central differences, h = 1e-5 s:
    error O(h²) of 1e-9)."""
    from ffsat_drake.tasks import Task
    from ffsat_drake.trajectory import DesiredTrajectorySource, ExcitedTrajectorySource

    start, gain = 3.0, np.arange(9.0).reshape(3, 3) / 10
    excitation = JointExcitation(num_joints=3, start=0.5, duration=2.0, amplitude=0.05)
    circle = dict(radius=0.5, omega=0.3, center=[2.3, 0.1, 0.0], normal=[0, 0, 1])
    source = DesiredTrajectorySource(
        tasks=[Task("end_effector")],
        circles=[CircleTrajectorySource(**circle, delay=start)],
        orientations=[None],
    )
    excited = ExcitedTrajectorySource(source=source, start=start, excitation=excitation, gain=gain)
    plain = CircleTrajectorySource(**circle)
    context = excited.CreateDefaultContext()
    for t in (0.0, 1.2, 2.9, 3.0, 4.7):
        dq, dqd, dqdd = excitation(t)
        expected = plain.evaluate(max(t - start, 0.0))
        if t < start:
            expected[3:] = 0.0
        expected = expected + np.concatenate([gain @ dq, gain @ dqd, gain @ dqdd])
        np.testing.assert_allclose(excited.evaluate(np.array([t]))[0], expected, atol=1e-12)
        context.SetTime(t)
        np.testing.assert_allclose(
            excited.get_output_port().Eval(context), expected, rtol=0, atol=1e-12
        )
    h = 1e-5
    for t in (1.2, 4.7):
        before, now, after = excited.evaluate(np.array([t - h, t, t + h]))
        np.testing.assert_allclose((after[:3] - before[:3]) / (2 * h), now[3:6], atol=1e-8)
        np.testing.assert_allclose((after[3:6] - before[3:6]) / (2 * h), now[6:], atol=1e-7)
    y_d, yd_dot = excited.outputs(np.array([1.2, 4.7]))
    np.testing.assert_allclose(y_d, excited.evaluate(np.array([1.2, 4.7]))[:, :3], atol=1e-12)
    np.testing.assert_allclose(yd_dot, excited.evaluate(np.array([1.2, 4.7]))[:, 3:6], atol=1e-12)


def test_new_fields_leave_the_run_keys_and_keep_known_booleans(paper):
    """The neutral values are left out of the run key's data (campaigns begun before resume),
    ``known: false``/``true`` stay booleans in it (the shipped payload study's keys), and the
    new fields change the key when set."""
    data = without_neutral(scenario_to_dict(paper[4]))
    assert "identification" not in data and "trajectory_start" not in data
    for known in (False, True):
        s = dataclasses.replace(paper[4], payload=dataclasses.replace(OBJECT, known=known))
        assert scenario_to_dict(s)["payload"]["known"] is known
    identified = _scenario(paper, known="identified")
    assert scenario_to_dict(identified)["payload"]["known"] == "identified"
    assert scenario_to_dict(identified)["identification"]["_tag"] == "!Momentum"
    keys = {run_key(_scenario(paper, known=k)) for k in (False, True, "identified")}
    assert len(keys) == 3


def _refusal(tmp_path, capsys, yaml: str) -> str:
    path = tmp_path / "s.yaml"
    path.write_text(yaml, "utf-8")
    code = R.main(["--config", str(path), "--scenarios", "90", "--duration", "1",
                   "--out", str(tmp_path / "out")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()
    return err


PAYLOAD_YAML = "  payload: {mass: 8.75, inertia: [0.05, 0.05, 0.05], offset: [0.05, 0, 0]"


@pytest.mark.parametrize(
    "lines, expected",
    [
        (
            [PAYLOAD_YAML + "}", "  identification: !Momentum {duration: 0.5, excitation: 0}"],
            "identification.excitation = 0.0: the excitation leaves m, m*c_x, m*c_y, m*c_z, "
            "I_xx, I_yy, I_zz, I_xy, I_xz, I_yz unobservable",
        ),
        (
            [PAYLOAD_YAML + ", known: identified}"],
            "payload.known = 'identified': needs identification: !Momentum",
        ),
        (
            [PAYLOAD_YAML + "}", "  identification: !Momentum {start: 0.8, duration: 0.5}"],
            "identification.duration = 0.5: ends the window at 1.3 s, after the 1 s run",
        ),
        (
            [PAYLOAD_YAML + ", known: maybe}"],
            "payload.known = 'maybe': must be true, false or 'identified'",
        ),
        (
            [
                PAYLOAD_YAML + ", known: identified}",
                "  identification: !Momentum {duration: 0.5}",
                "  controller: !JointPd {}",
            ],
            "payload.known = 'identified': needs controller !IoDecoupling",
        ),
    ],
    ids=[
        "unobservable",
        "identified without a window",
        "window after the run",
        "not a choice",
        "a law without the port",
    ],  # fmt: skip
)
def test_bad_identification_is_one_line_and_exit_2(tmp_path, capsys, lines, expected):
    err = _refusal(tmp_path, capsys, "\n".join(["scenario_90:", *lines]) + "\n")
    assert expected in err, err


def test_the_issues_scenario_loads(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "scenario_90:\n"
        "  payload: {mass: 8.75, inertia: [0.05, 0.05, 0.05], offset: [0.05, 0, 0], "
        "known: false}\n"
        "  identification: !Momentum {start: 0.0, duration: 10.0, excitation: 0.05}\n",
        "utf-8",
    )
    s = load_scenarios(path)[90]
    assert s.identification == Momentum(start=0.0, duration=10.0, excitation=0.05)
    assert s.payload.known is False and s.trajectory_start == 0.0


def test_study_errors_are_the_central_inertia_and_the_reach():
    """The study's error measures (``studies/identification/parameters.py``) against their
    definitions: a known perturbation of the true object gives back its mass, its centre of
    mass's displacement over the reach, and its principal moments' largest relative change
    (Drake's own central inertia of the perturbed object, independent of the script's shift)."""
    from pydrake.multibody.tree import RotationalInertia, SpatialInertia
    from scripts import load_script

    from ffsat_drake.identification import parameters_of

    study = load_script("studies/identification/parameters.py")
    moments, c = np.array([0.05, 0.06, 0.07]), np.array([0.05, 0.01, 0.0])
    M = SpatialInertia.MakeFromCentralInertia(8.75, c, RotationalInertia(*moments))
    truth = parameters_of(M)
    moved = parameters_of(
        SpatialInertia.MakeFromCentralInertia(
            8.75 * 1.01, c + [0.003, 0, 0], RotationalInertia(*(moments * [1, 1.04, 0.98]))
        )
    )
    e = study.errors(moved, truth, reach=3.0)
    assert e["mass_error"] == pytest.approx(0.01, rel=1e-9)
    assert e["com_error_of_reach"] == pytest.approx(0.001, rel=1e-9)
    assert e["inertia_error"] == pytest.approx(0.04, rel=1e-9)
    assert np.isnan(study.errors(np.full(10, np.nan), truth, reach=3.0)["mass_error"])


@pytest.mark.slow  # a 2 s window, ~10 s
def test_a_study_row_reproduces(paper):
    """The first shipped row of scenario 4's noise (2 s window) is simulated again, and its
    estimate is the stored one to the CSV's 17 digits (the run is deterministic: seeded)."""
    import csv

    from scripts import ROOT, load_script

    study = load_script("studies/identification/parameters.py")
    with (ROOT / "studies/identification/parameters.csv").open(encoding="utf-8") as f:
        row = next(r for r in csv.DictReader(f) if r["scenario"] == "94" and r["window"] == "2.0")
    scenario = load_scenarios(ROOT / "studies/identification/scenarios.yaml")[94]
    again = study.run(scenario, 2.0, int(row["seed"]), reach=3.0)
    for name in study.COLUMNS[7:]:
        assert float(row[name]) == pytest.approx(again[name], rel=1e-12, abs=1e-15), name


def test_the_estimator_solves_no_more_after_the_window(paper):
    """Its periodic update rewrites the sums at every tick, after the window too: the solution
    is kept while they are unchanged (it was re-solved at every read, 0.8 ms each, doubling the
    cost of a 110 s identified run), and the estimate read after the window is the same."""
    scenario = _scenario(paper, known="identified", window=0.5, duration=1.0)
    built = build_diagram(scenario)
    simulator = make_simulator(built, scenario)
    estimator = built.diagram.GetSubsystemByName("payload_estimator")
    solves, solve = [], estimator._solve
    estimator._solve = lambda context: solves.append(context.get_time()) or solve(context)
    simulator.AdvanceTo(0.6)
    port = estimator.get_payload_estimate_output_port()
    context = estimator.GetMyContextFromRoot(simulator.get_context())
    after_window, estimate = len(solves), port.Eval(context).copy()
    simulator.AdvanceTo(1.0)  # 400 ticks and 40 logged samples later
    assert len(solves) == after_window and max(solves) <= 0.5 + 1e-3 + 1e-9  # its last read
    np.testing.assert_array_equal(port.Eval(context), estimate)


def test_the_shipped_study_meets_the_criteria_with_an_honest_covariance():
    """``studies/identification/parameters.csv``, Table 1's scenario 4 noise over the issue's
    10 s window (20 seeds): the issue's criteria (the mass within 1 %, the centre of mass
    within 2 % of the reach, the principal inertia within 5 %, median), no parameter biased
    (the mean of (π̂ − π)/σ within Student's 99 % interval of its seeds) and the logged σ the
    seeds' scatter (their ratio within the 99 % chi-square interval for 20 seeds). The rows
    themselves are the simulator's (``test_a_study_row_reproduces``)."""
    import csv

    from scipy import stats
    from scripts import ROOT

    from ffsat_drake.identification import PARAMETER_NAMES

    with (ROOT / "studies/identification/parameters.csv").open(encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if (r["scenario"], r["window"]) == ("94", "10.0")]
    assert len(rows) == 20
    assert max(float(r["mass_error"]) for r in rows) <= 0.01
    assert max(float(r["com_error_of_reach"]) for r in rows) <= 0.02
    assert np.median([float(r["inertia_error"]) for r in rows]) <= 0.05
    truth = payload_parameters(mass=OBJECT.mass, inertia=OBJECT.inertia, offset=OBJECT.offset)
    estimate = np.array([[float(r[f"estimate_{n}"]) for n in PARAMETER_NAMES] for r in rows])
    sigma = np.array([[float(r[f"sigma_{n}"]) for n in PARAMETER_NAMES] for r in rows])
    z = (estimate - truth) / sigma
    n = len(rows)
    t = stats.t.ppf(0.995, n - 1)
    assert np.all(np.abs(z.mean(axis=0)) <= t * z.std(axis=0, ddof=1) / np.sqrt(n))
    ratio = estimate.std(axis=0, ddof=1) / sigma.mean(axis=0)
    low, high = np.sqrt(stats.chi2.ppf([0.005, 0.995], n - 1) / (n - 1))
    assert np.all((low <= ratio) & (ratio <= high)), ratio


def test_the_tracking_pages_table_is_the_scripts_output():
    """The table on studies/identification/tracking/README.md (and on the study's page) is
    tracking_summary.py's on the shipped folder, whose identified rows are the
    instrumental-variable estimator's: the identified 0.875 kg object's steady error is the
    known one's within 0.1 % in every seed (least squares' was 0.994-1.008)."""
    from scripts import ROOT, load_script

    from ffsat_drake.campaigns.store import read_campaign

    summary = load_script("studies/identification/tracking_summary.py")
    folder = ROOT / "studies" / "identification" / "tracking"
    rows = summary.read(folder)
    table = summary.table(rows)
    for page in (folder / "README.md", folder.parent / "README.md"):
        assert table in page.read_text(), page
    rows = read_campaign(folder / "campaign.csv", columns=None)
    runs = {(r["seed"], r["payload.known"]): r for r in rows if r["payload.mass"] == "0.875"}
    ratios = [
        float(runs[(seed, "identified")]["rms_e_steady"]) / float(r["rms_e_steady"])
        for (seed, known), r in runs.items()
        if known == "True" and (seed, "identified") in runs
    ]
    assert len(ratios) == 11 and max(abs(x - 1.0) for x in ratios) < 1e-3
