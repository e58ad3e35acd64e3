"""The shipped payload study (``studies/disturbances/payload/``, README "Measured: the payload")
against what does not need the simulation: without a payload, the integral term's steady error
is the start-up error's tail in the closed form of e⃛ + K_d ë + K_p ė + K_i e = 0."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import paper_reference
import pytest
from scipy.linalg import expm

from ffsat_drake.analysis.statistics import geometric_interval
from ffsat_drake.campaigns.store import read_campaign

FOLDER = Path(__file__).resolve().parents[1] / "studies" / "disturbances" / "payload"
KP, KD, R, W = 10.0, 50.0, 0.5, 0.03 * math.pi  # scenario 62: the paper's gains and circle


def _errors(mass: float, ki: float) -> list[float]:
    rows = read_campaign(FOLDER / "campaign.csv", columns=None)
    point = [row for row in rows if float(row["payload.mass"]) == mass]
    return [row["rms_e_steady"] for row in point
            if row["status"] == "ok" and float(row["controller.ki"]) == ki]  # fmt: skip


def _closed_form_steady_rms(ki: float) -> float:
    """The steady-window (60-100 s) RMS |e| of the noiseless loop from the start: e(0) the tool
    at the initial pose (the numpy model) against y_d(0) = c + r x̂, ė(0) = -ẏ_d(0) (at rest),
    the integral of e zero; per axis e⃛ = -K_d ë - K_p ė - K_i e (K_i = 0: ë = -K_d ė - K_p e)."""
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, -1.0, -0.3])
    e0 = paper_reference.end_effector_position(q0) - np.array([2.3 + R, 0.1, 0.0])
    e_dot0 = -np.array([0.0, R * W, 0.0])
    if ki:
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -KP, -KD]])  # [∫e, e, ė]
        x0, row = np.vstack([np.zeros(3), e0, e_dot0]), 1
    else:
        A, x0, row = np.array([[0.0, 1.0], [-KP, -KD]]), np.vstack([e0, e_dot0]), 0
    step, x = expm(A * 0.01), expm(A * 60.0) @ x0  # 10 ms steps over [60, 100] s
    e = []
    for _ in range(4001):
        e.append(x[row])
        x = step @ x
    e = np.array(e)
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def test_without_a_payload_the_integral_terms_error_is_its_slow_tail():
    """K_i = 2: the slow pair of s³ + 50 s² + 10 s + 2 (≈ -0.1 ± 0.17i) still holds 6.7e-5 m of
    the 0.11 m start-up error in the steady window; the torque noise (2e-6 m without K_i) adds
    to it in quadrature, 0.05 %. The 20 seeds' geometric mean within 1 % of the closed form;
    K_i = 0 leaves 1.6e-7 m of tail, so its error is the noise's, 10x below."""
    tail = _closed_form_steady_rms(2.0)
    assert 6e-5 < tail < 7.5e-5
    assert geometric_interval(_errors(0.0, 2.0))[0] == pytest.approx(tail, rel=0.01)
    assert _closed_form_steady_rms(0.0) < 2e-7
    assert max(_errors(0.0, 0.0)) < 0.1 * tail
