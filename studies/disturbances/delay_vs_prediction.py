"""The delay study against what the loop's own equations predict, delay by delay.

Where it stops tracking: ``loop_analysis.delay_margin`` of scenario 61's gains (K_p = 10, K_d = 50,
1 ms periods) is 30.8 ms, so a delay of k ≤ 30 periods is stable and k ≥ 31 is not.

What a stable delay costs: the controller compares the end effector's position of τ = k h ago
with today's y_d (its feed-forward ÿ_d is today's), so in the steady state the delayed
position follows y_d and the true one leads it by τ. On the circle (radius r, rate ω), that is
the chord D = 2 r sin(ω τ / 2) ≈ r ω τ (a noiseless run gives it to 0.06 %). With noise the
error is D + n, and its mean square D² + 2 D n̄_t + |n|², with n̄_t the run's mean error along
the motion. The prediction √(D² + e₀²) takes e₀ from the same seed without delay (the same
noise streams: |n|² as at k = 0) and n̄_t = 0, its expectation over seeds, which the 20 seeds
only estimate. So the table gives n̄_t too, per run (e² − e₀² − D²)/(2 D): the same at every
delay, if a delay only adds its chord to the same noise.

    python studies/disturbances/delay_vs_prediction.py DELAY_DIR [--figure F.png]

prints the table (markdown) and what it shows, and with ``--figure`` draws the measured error
(geometric means, 95 % intervals) over the prediction, the margin marked.
"""

from __future__ import annotations

import argparse
import math
import statistics as stdlib_statistics
from pathlib import Path

import numpy as np

from ffsat_drake.analysis.statistics import describe, geometric_interval
from ffsat_drake.campaigns.grid import stopped_at
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.config import load_scenarios
from ffsat_drake.loop_analysis import delay_margin
from ffsat_drake.util import save_figure

HERE = Path(__file__).parent
DELAY = "measurement_delay"
SCENARIO = 61
#: Up to this delay [s] the loop's linear model leaves the noise's own error as at k = 0
#: (within 1 %: tests/test_delay_vs_prediction.py); nearer the margin the delay amplifies it.
STEADY_NOISE = 0.020


def loop(scenario_id: int = SCENARIO) -> dict:
    """Scenario ``scenario_id``'s period h [s], delay margin [s] and circle (radius r [m], ω)."""
    scenario = load_scenarios(HERE / "scenarios.yaml")[scenario_id]
    c = scenario.controller
    circle = scenario.robot.end_effectors[0].trajectory
    return {"period": c.period, "margin": delay_margin(kp=c.kp, kd=c.kd, period=c.period),
            "radius": circle.radius, "omega": circle.omega}  # fmt: skip


def chord(delay: float, *, radius: float, omega: float) -> float:
    """|y_d(t + delay) - y_d(t)| on the circle [m]: the steady error a delay of ``delay`` [s]
    costs without noise."""
    return 2.0 * radius * abs(math.sin(omega * delay / 2.0))


def comparison(folder: Path, model: dict) -> list[dict]:
    """Per delay k [periods] of ``folder``'s campaign.csv, ascending: {"k", "delay" [s], "runs",
    "ok", "errors" (the successful runs' steady RMS errors [m]), "stops" (the failed runs' stop
    times [s]), "stable" (k h below the margin), "chord" [m], "predicted" (per successful seed
    with a run at k = 0: √(D² + e₀²); none at k = 0 itself), "ratios" (measured / predicted,
    those seeds), "offsets" (seed -> n̄_t [m])}."""
    points: dict[int, dict] = {}
    for row in read_campaign(folder / CAMPAIGN_FILE, columns=None):
        point = points.setdefault(int(row[DELAY]), {"runs": 0, "by_seed": {}, "stops": []})
        point["runs"] += 1
        if row["status"] == "ok":
            point["by_seed"][row["seed"]] = row["rms_e_steady"]
        else:
            point["stops"].append(stopped_at(row["error"]))
    undelayed = points.get(0, {"by_seed": {}})["by_seed"]
    out = []
    for k, point in sorted(points.items()):
        delay = k * model["period"]
        d = chord(delay, radius=model["radius"], omega=model["omega"])
        seeds = [s for s in point["by_seed"] if s in undelayed] if k else []
        predicted = {s: math.hypot(d, undelayed[s]) for s in seeds}
        out.append({"k": k, "delay": delay, "runs": point["runs"], "ok": len(point["by_seed"]),
                    "errors": list(point["by_seed"].values()), "stops": point["stops"],
                    "stable": delay < model["margin"], "chord": d,
                    "predicted": list(predicted.values()),
                    "ratios": [point["by_seed"][s] / p for s, p in predicted.items()],
                    "offsets": {s: (point["by_seed"][s] ** 2 - undelayed[s] ** 2 - d * d)
                                / (2 * d) for s in seeds}})  # fmt: skip
    return out


def _interval(values: list[float], digits: int = 3) -> str:
    if len(values) < 2:
        return "-"
    g, low, high = geometric_interval(values)
    return f"{g:.{digits}g} ({low:.{digits}g}-{high:.{digits}g})"


def markdown(rows: list[dict], model: dict) -> str:
    lines = [
        "| delay [ms] | ok/runs | steady RMS \\|e\\| [m] | chord D [m] | predicted √(D² + e₀²) [m] "
        "| measured ÷ predicted | n̄_t [m] (mean ± s.e. over the seeds) "
        "| failed runs stopped at t [s] (median, range) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        stops = [t for t in r["stops"] if math.isfinite(t)]
        stopped = (
            f"{stdlib_statistics.median(stops):.3g} ({min(stops):.3g}-{max(stops):.3g})"
            if stops
            else "-"
        )
        predicted = f"{np.mean(r['predicted']):.3g}" if r["predicted"] else "-"
        d = describe(list(r["offsets"].values()))
        offset = f"{d['mean']:.2g} ± {d['sem']:.2g}" if d["count"] > 1 else "-"
        lines.append(f"| {1e3 * r['delay']:g} | {r['ok']}/{r['runs']} | {_interval(r['errors'])} "
                     f"| {r['chord']:.3g} | {predicted} | {_interval(r['ratios'])} | {offset} "
                     f"| {stopped} |")  # fmt: skip
    lines += ["", *statements(rows, model)]
    return "\n".join(lines)


def statements(rows: list[dict], model: dict) -> list[str]:
    """What the table shows: the margin against the runs, and the error over 0-10 ms."""
    margin_ms = 1e3 * model["margin"]
    agree = all((r["ok"] == r["runs"]) == r["stable"] for r in rows)
    ok = [r for r in rows if r["ok"] == r["runs"]]
    failed = [r for r in rows if r["ok"] == 0]
    out = [
        f"- the delay margin of the gains (loop_analysis.delay_margin) is {margin_ms:.1f} ms; "
        + (
            "every run inside it is ok and every run past it stopped at its dynamic "
            f"singularity: the loop stops tracking between {1e3 * ok[-1]['delay']:g} and "
            f"{1e3 * failed[0]['delay']:g} ms"
            if agree and ok and failed
            else "every delay studied is inside it, and every run tracked"
            if agree and not failed
            else "the runs do not all agree with it (see the table)"
        )
    ]
    by_k = {r["k"]: r for r in rows}
    last = max((r for r in ok if r["delay"] <= 0.010 + 1e-12), key=lambda r: r["k"], default=None)
    if 0 in by_k and by_k[0]["errors"] and last and last["k"] > 0:
        g0, g1 = geometric_interval(by_k[0]["errors"])[0], geometric_interval(last["errors"])[0]
        out.append(
            f"- from 0 to {1e3 * last['delay']:g} ms the steady error grows from {g0:.3g} m to "
            f"{g1:.3g} m ({g1 / g0:.3g}×); the delay's chord r ω τ equals the noise's error "
            f"at τ = {1e3 * g0 / (model['radius'] * abs(model['omega'])):.2g} ms"
        )
    compared = [r for r in ok if len(r["ratios"]) >= 2]
    if compared:
        g = [geometric_interval(r["ratios"]) for r in compared]
        inside = [r for r, (_, low, high) in zip(compared, g, strict=True) if low <= 1 <= high]
        every = [x for r in compared for x in r["ratios"]]
        out.append(
            f"- measured ÷ predicted: geometric means {min(x[0] for x in g):.3g} to "
            f"{max(x[0] for x in g):.3g} over the stable delays, the 95 % interval containing 1 "
            f"at {len(inside)} of {len(compared)}; single runs {min(every):.3g} to {max(every):.3g}"
        )
    early = [r for r in compared if r["delay"] <= STEADY_NOISE + 1e-12]  # the noise as at k = 0
    seeds = set.intersection(*(set(r["offsets"]) for r in early)) if early else set()
    if len(seeds) >= 2 and len(early) == 1:  # one delay: n̄_t alone, over many seeds
        per_seed = describe([early[0]["offsets"][s] for s in seeds])
        out.append(
            f"- n̄_t at {1e3 * early[0]['delay']:g} ms over {per_seed['count']} seeds: "
            f"{per_seed['mean']:.2g} ± {per_seed['sem']:.2g} m (± s.e.; the seeds spread by "
            f"{per_seed['std']:.2g} m), {abs(per_seed['mean']) / per_seed['sem']:.2g} standard "
            "errors from 0"
        )
    elif len(seeds) >= 2:
        spread = max(np.ptp([r["offsets"][s] for r in early]) for s in seeds)
        per_seed = describe([np.mean([r["offsets"][s] for r in early]) for s in seeds])
        out.append(
            f"- a delay adds its chord to the same noise: each run's n̄_t is the same at every "
            f"delay up to {1e3 * early[-1]['delay']:g} ms within {spread:.2g} m, while the "
            f"seeds spread by {per_seed['std']:.2g} m; their mean, {per_seed['mean']:.2g} ± "
            f"{per_seed['sem']:.2g} m (± s.e.), is what sets measured ÷ predicted apart from 1, "
            "at every delay alike (the same seeds)"
        )
    return out


def plot(rows: list[dict], model: dict, path: Path) -> Path:
    """The steady error against the delay: measured (geometric means, 95 % CI), predicted,
    the chord alone, the margin; the failed delays marked along the top."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    done = [r for r in rows if len(r["errors"]) >= 2]
    g = np.array([geometric_interval(r["errors"]) for r in done]).reshape(-1, 3)
    ms = np.array([1e3 * r["delay"] for r in done])
    ax.errorbar(ms, g[:, 0], yerr=[g[:, 0] - g[:, 1], g[:, 2] - g[:, 0]], marker="o",
                capsize=3, color="k", ls="none", label="measured (scenario 61)")  # fmt: skip
    predicted = [r for r in done if r["predicted"]]
    ax.plot([1e3 * r["delay"] for r in predicted],
            [geometric_interval(r["predicted"])[0] for r in predicted],
            color="C0", label="predicted √(D² + e₀²)")  # fmt: skip
    fine = np.linspace(0.0, 1e3 * model["margin"], 200)
    D = [chord(1e-3 * t, radius=model["radius"], omega=model["omega"]) for t in fine]
    ax.plot(fine, D, color="C1", ls=":", label="chord D = 2 r sin(ωτ/2) alone")
    ax.axvline(1e3 * model["margin"], color="C3", ls="--",
               label=f"delay margin {1e3 * model['margin']:.1f} ms")  # fmt: skip
    ax.set_yscale("log")
    low, top = (0.5 * g[:, 1].min(), 1.5 * g[:, 2].max()) if len(g) else (1e-5, 1e-2)
    failed = [1e3 * r["delay"] for r in rows if r["ok"] == 0]
    if failed:
        ax.plot(failed, [top] * len(failed), "x", color="C3", ms=8,
                label="every run stopped at its dynamic singularity")  # fmt: skip
    ax.set_ylim(low, 1.5 * top)
    ax.set(xlabel="measurement delay τ [ms]", ylabel="steady RMS |e| [m]",
           title="Measurement delay: the steady error and where tracking stops")  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")
    return save_figure(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("delay", type=Path, help="the delay study's --out folder")
    parser.add_argument("--figure", type=Path, help="also draw the comparison as this PNG")
    args = parser.parse_args(argv)
    if not (args.delay / CAMPAIGN_FILE).is_file():
        parser.error(f"{args.delay}: no {CAMPAIGN_FILE} there")
    model = loop()
    rows = comparison(args.delay, model)
    print(markdown(rows, model))
    if args.figure:
        plot(rows, model, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
