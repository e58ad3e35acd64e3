"""Summary metrics of one run's results (the numbers in summary.csv and the sweeps), and the
deviation of a run from its noiseless twin (what the noise did, without the shared transient).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

from ffsat_drake.config.capture import DEFAULT_DETUMBLE_THRESHOLD

#: Metric name -> (description, unit), in the order of the summary table. |e| is over every
#: end effector's position (a pose task's orientation rows are left out: other units).
METRICS = {
    "rms_e": ("RMS |e| over the whole run", "m"),
    "max_e": ("max |e| over the whole run", "m"),
    "rms_e_steady": ("RMS |e| in the steady window", "m"),
    "max_e_steady": ("max |e| in the steady window", "m"),
    "final_e": ("|e| at the end", "m"),
    "rms_u": ("RMS |u| of the applied torques", "N·m"),
    "max_cond_G": ("max cond of the controller's matrix (Ḡ; J* for the baselines)", "1"),
    "min_gjm_sigma": ("min σ_min(J*) over the run: the singularity margin", "m/rad"),
    "max_base_attitude": ("max |Euler angle − its start| of the base", "deg"),
    "tick_time": ("controller compute time per control tick", "s"),
    "com_drift": ("max |p_com(t) − p_com(0)|", "m"),
    "momentum_drift": ("max |h(t) − h(0)| (spatial momentum about the COM)", "N·m·s, N·s"),
}


#: The reaction wheels' metrics and the held base's (``Scenario.reaction_wheels``,
#: ``parts.add_wheel_limits``): only a run with wheels has them, so a campaign without wheels
#: keeps its columns (``metrics_of``). Over the logged samples; the torque is the applied one
#: (after the noise and the limits) on the wheels' share of u (its last w entries).
WHEEL_METRICS = {
    "max_wheel_speed": ("max |a wheel's speed relative to the base|", "rad/s"),
    "max_wheel_torque": ("max |a wheel's applied torque|", "N·m"),
    "wheel_limit_time": ("time with a wheel at its torque or speed limit", "s"),
    "rms_base_attitude_steady": (
        "RMS |Euler angles − their start| of the base in the steady window",
        "deg",
    ),
}


#: A run with a target's metrics (issue #31), added to :func:`summarize`'s only for such a run
#: (its results have ``capture_event``): the paper's columns stay as they are.
CAPTURE_METRICS = {
    "captured": ("1 if the weld was switched on and held to the end, else 0", "1"),
    "capture_time": ("time of the weld's switch (NaN: none)", "s"),
    "capture_speed": ("|v_EH| at the switch: the grapple frame's speed relative to E", "m/s"),
    "peak_contact_force": ("max |contact force| on the object", "N"),
    "final_stack_rate": ("|ω_WB| of the base at the end (the stack's rate once held)", "deg/s"),
    "detumble_time": (
        "time after the grasp from which |ω_WB| stays below capture.detumble_threshold "
        "(NaN: not by the end, or no grasp)",
        "s",
    ),
    "peak_base_rate": ("max |ω_WB| of the base over the run", "deg/s"),
}


def metrics_of(*, wheels: bool, target: bool = False) -> dict[str, tuple[str, str]]:
    """The metrics (name -> (description, unit)) of a run with or without reaction wheels and a
    target to catch."""
    return {**METRICS, **(WHEEL_METRICS if wheels else {}), **(CAPTURE_METRICS if target else {})}


#: ``phase``'s value from which the weld holds (``capture.DETUMBLE``; then ``capture.HOLD``).
HELD_PHASE = 2.0


def capture_summary(results: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The :data:`CAPTURE_METRICS` of a run with a target, from its logs ``capture_event``
    ((t, |p_EH|, |v_EH|) at the switch, NaN if none), ``phase``, ``contact_force``,
    ``detumble_threshold`` (deg/s) and the base's angular velocity (the first free body's ω,
    ``v``'s first three columns: the stack's once the arm is at rest)."""
    t_grasp, _, speed = (float(x) for x in results["capture_event"])
    names = [str(n) for n in results["v_names"][:3]]
    if not all(n.endswith(f"_w{axis}") for n, axis in zip(names, "xyz", strict=True)):
        raise ValueError(f"v_names starts with {names}; expected the base's ω (…_wx, _wy, _wz)")
    rate = np.degrees(np.linalg.norm(results["v"][:, :3], axis=1))
    # Results saved before the field existed ran at its default.
    threshold = float(results.get("detumble_threshold", DEFAULT_DETUMBLE_THRESHOLD))
    return {
        "captured": float(math.isfinite(t_grasp) and results["phase"][-1] >= HELD_PHASE),
        "capture_time": t_grasp,
        "capture_speed": speed,
        "peak_contact_force": _max_norm(results["contact_force"]),
        "final_stack_rate": float(rate[-1]),
        "detumble_time": detumble_time(results["t"], rate, t_grasp, threshold),
        "peak_base_rate": float(np.max(rate)),
    }


def detumble_time(t: np.ndarray, rate: np.ndarray, t_grasp: float, threshold: float) -> float:
    """The time after ``t_grasp`` from which ``rate`` (sampled at ``t``) stays below
    ``threshold``: the first sample after the grasp with every later one below it, less
    ``t_grasp``; NaN without a grasp or if the last sample is not below."""
    if not math.isfinite(t_grasp) or rate[-1] >= threshold:
        return math.nan
    above = np.flatnonzero((rate >= threshold) | (t < t_grasp))
    first = above[-1] + 1 if len(above) else 0
    return float(t[first] - t_grasp)


#: The metrics that are wall time on the machine that ran the run, not functions of the
#: configuration: the same run gives other values on another run or worker.
TIMING_METRICS = ("tick_time",)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=-1)))) if len(x) else float("nan")


def _max_norm(x: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(x, axis=-1))) if len(x) else float("nan")


def end_effector_columns(results: Mapping[str, np.ndarray]) -> dict[str, list[int]]:
    """Frame name -> the columns of its outputs in ``e``, ``y``, ... (in order), from
    ``task_names``; results without it (saved before it existed): the paper's end effector."""
    names = results.get("task_names")
    if names is None:
        return {"end_effector": list(range(results["e"].shape[1]))}
    groups: dict[str, list[int]] = {}
    for i, name in enumerate(names):
        groups.setdefault(str(name).rsplit("/", 1)[0], []).append(i)
    return groups


def position_error(results: Mapping[str, np.ndarray], key: str = "e") -> np.ndarray:
    """``results[key]`` (K x m) restricted to the position outputs (K x 3 per end effector),
    from ``task_names`` (results without it: every column)."""
    x = results[key]
    names = results.get("task_names")
    if names is None or x.ndim != 2 or x.shape[1] != len(names):
        return x
    columns = [i for i, name in enumerate(names) if str(name).rsplit("/", 1)[-1] in "xyz"]
    return x if len(columns) == x.shape[1] else x[:, columns]


def _minimum(results: Mapping[str, np.ndarray], key: str) -> float:
    return float(np.min(results[key])) if key in results else math.nan


def tick_time(results: Mapping[str, np.ndarray]) -> float:
    """The controller's mean compute time per evaluation [s] (one per control tick when
    sampled), from the run's metadata; NaN for results saved without it."""
    if "meta" not in results:
        return math.nan
    timing = json.loads(str(results["meta"])).get("controller", {})
    ticks = timing.get("evaluations", 0)
    return timing["seconds"] / ticks if ticks else math.nan


def steady_mask(t: np.ndarray, steady_fraction: float) -> np.ndarray:
    """The steady window: t >= steady_fraction · (the run's duration)."""
    return t >= steady_fraction * t[-1]


def wheel_summary(results: Mapping[str, np.ndarray], steady: np.ndarray) -> dict[str, float]:
    """The WHEEL_METRICS of a run with wheels (``wheel_speed``, ``wheel_at_limit`` logged;
    ``steady``: the steady window's mask)."""
    speed, t = results["wheel_speed"], results["t"]
    torque = results["u"][:, -speed.shape[1] :]
    at_limit = results["wheel_at_limit"].any(axis=1)[:-1]  # held until the next sample
    attitude = results["euler_xyz"] - results["euler_xyz"][0]
    return {
        "max_wheel_speed": float(np.max(np.abs(speed))),
        "max_wheel_torque": float(np.max(np.abs(torque))),
        "wheel_limit_time": float(np.sum(np.diff(t)[at_limit])),
        "rms_base_attitude_steady": float(np.degrees(rms(attitude[steady]))),
    }


def summarize(results: dict[str, np.ndarray], *, steady_fraction: float) -> dict[str, float]:
    """The METRICS of one run, from the true tracking error e and the logged signals; the
    WHEEL_METRICS if it has reaction wheels; with a target, the :data:`CAPTURE_METRICS` too."""
    e, t = position_error(results), results["t"]
    steady = steady_mask(t, steady_fraction)
    wheels = wheel_summary(results, steady) if "wheel_speed" in results else {}
    return {
        "rms_e": rms(e),
        "max_e": _max_norm(e),
        "rms_e_steady": rms(e[steady]),
        "max_e_steady": _max_norm(e[steady]),
        "final_e": float(np.linalg.norm(e[-1])),
        "rms_u": rms(results["u"]),
        "max_cond_G": float(np.max(results["cond_G"])),
        "min_gjm_sigma": _minimum(results, "gjm_min_singular_value"),
        "max_base_attitude": float(
            np.degrees(np.max(np.abs(results["euler_xyz"] - results["euler_xyz"][0])))
        ),
        "tick_time": tick_time(results),
        "com_drift": _max_norm(results["com"] - results["com"][0]),
        "momentum_drift": float(np.max(np.abs(results["momentum"] - results["momentum"][0]))),
        **wheels,
        **(capture_summary(results) if "capture_event" in results else {}),
    }


def deviation(
    run: Mapping[str, np.ndarray],
    reference: Mapping[str, np.ndarray],
    *,
    steady_fraction: float,
    key: str = "e",
) -> float:
    """RMS over the steady window of |x(t) − x_ref(t)| (x = ``run[key]``: the tracking error e by
    default, or e.g. the commanded torque ``u_cmd``), the reference a run of the same scenario
    without noise (its twin): the noise's effect without the start-up transient every run
    shares. ValueError if the two were logged at other times."""
    t, t_ref = run["t"], reference["t"]
    if t.shape != t_ref.shape or not np.allclose(t, t_ref):
        raise ValueError(
            f"the run was logged at other times than its reference ({len(t)} samples to "
            f"{t[-1]:g} s against {len(t_ref)} to {t_ref[-1]:g} s): run them with the same "
            "duration and log period"
        )
    steady = steady_mask(t_ref, steady_fraction)
    return rms((position_error(run, key) - position_error(reference, key))[steady])
