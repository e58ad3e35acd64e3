"""The base held by three reaction wheels (``--robot paper_wheels``, base_task attitude) against
the paper's free-floating base, under Table 1's noise: for each scenario of the held campaign
(this folder), its runs against the paper's law's runs of the same scenario in the laws'
comparison campaign (``studies/laws``, its ``io_decoupling`` rows, the same seeds):

- the base's largest attitude change (``max_base_attitude``, deg): held against free;
- the end effector's steady error (``rms_e_steady``, ``max_e_steady``): the ratio held / free of
  the geometric means, with Welch's 95 % interval on the logs
  (``statistics.ratio_of_geometric_means``). The samples are not paired: a seed draws the noise
  of every actuated joint, and with the wheels there are six, so the arm's noise differs after
  the first sample;
- the wheels' peaks over the runs (``max_wheel_speed``, ``max_wheel_torque``) and the time any
  wheel spent at a limit (``wheel_limit_time``);
- how the noise reaches the base: the base's steady RMS attitude error
  (``rms_base_attitude_steady``), geometric mean and 95 % interval per scenario, and the noise's
  part of it, sqrt(mean of its square − the noiseless run's square) (scenario 0's: the sampled
  law's own floor, which the noise adds to in the mean square), with the Student-t interval of
  that mean. Between Table 1's scenarios that differ by one noise only (:data:`SCALINGS`) the
  ratio of the noise's parts (its interval from the two intervals' ends, conservative) says
  how the error grows with the noise: as the noise (linear: 10x from δu 1e-3 to 1e-2, 100x
  from the small to the large state noise) or as its square (100x, 10⁴x).

    python studies/free_flying/held_vs_free.py HELD_DIR LAWS_DIR [--figure F.png]

prints the tables (markdown) and with ``--figure`` draws the held and the free base side by side.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ffsat_drake.analysis.statistics import describe, geometric_interval, ratio_of_geometric_means
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.util import save_figure

LAW = "io_decoupling"
#: (A, B, what differs, the noise's ratio A / B): Table 1's scenarios that differ by one noise.
SCALINGS = (
    (8, 7, "δu 1e-3 → 1e-2, no state noise", 10.0),
    (4, 1, "δ0, δ1 (1e-4, 1e-5) → (1e-2, 1e-3), no torque noise", 100.0),
)
#: (C, state noise alone, torque noise alone): Table 1's scenarios with both noises and the two
#: with one of them each; independent noises add in mean square, so the noise's part of C's
#: error is predicted as sqrt(part(state)² + part(torque)²).
COMBINED = ((2, 1, 7), (3, 1, 8), (5, 4, 7), (6, 4, 8))
NOISELESS = 0


def ok_values(folder: Path, metric: str, *, law: str | None = None) -> dict[int, list[float]]:
    """Scenario -> the ``metric`` of ``folder``'s successful runs (of ``law`` only, if given)."""
    out: dict[int, list[float]] = {}
    for row in read_campaign(folder / CAMPAIGN_FILE, columns=None):
        if row["status"] == "ok" and (law is None or row["law"] == law):
            out.setdefault(row["scenario"], []).append(float(row[metric]))
    return dict(sorted(out.items()))


def _counts(folder: Path) -> dict[int, tuple[int, int]]:
    counts: dict[int, list[int]] = {}
    for row in read_campaign(folder / CAMPAIGN_FILE, columns=None):
        c = counts.setdefault(row["scenario"], [0, 0])
        c[0] += row["status"] == "ok"
        c[1] += 1
    return {s: (ok, n) for s, (ok, n) in sorted(counts.items())}


def comparison(held: Path, laws: Path) -> list[dict]:
    """Per scenario of the held campaign: its counts, the held and the free base's largest
    attitude change (describe), each steady error's ratio held / free (None with fewer than two
    runs on a side), the wheels' peaks (max over the runs) and the base's steady RMS attitude
    error (geometric interval)."""
    free = {m: ok_values(laws, m, law=LAW) for m in ("max_base_attitude", *_ERRORS)}
    mine = {m: ok_values(held, m) for m in ("max_base_attitude", *_ERRORS, *_WHEELS, _BASE)}
    out = []
    for s, (ok, runs) in _counts(held).items():
        row = {"scenario": s, "ok": ok, "runs": runs}
        row["held_attitude"] = describe(mine["max_base_attitude"].get(s, []))
        row["held_attitude_max"] = max(mine["max_base_attitude"].get(s, [np.nan]))
        row["free_attitude"] = describe(free["max_base_attitude"].get(s, []))
        for m in _ERRORS:
            a, b = mine[m].get(s, []), free[m].get(s, [])
            row[m] = ratio_of_geometric_means(a, b) if min(len(a), len(b)) >= 2 else None
        for m in _WHEELS:
            row[m] = max(mine[m].get(s, [np.nan]))
        row[_BASE] = geometric_interval(mine[_BASE].get(s, []))
        row["noise_part"] = noise_part(mine[_BASE].get(s, []), _floor(mine[_BASE]))
        out.append(row)
    return out


_ERRORS = ("rms_e_steady", "max_e_steady")
_WHEELS = ("max_wheel_speed", "max_wheel_torque", "wheel_limit_time")
_BASE = "rms_base_attitude_steady"


def noise_part(values: list[float], floor: float) -> tuple[float, float, float]:
    """(sqrt(mean(v² − floor²)), and the square roots of that mean's 95 % interval, floored at
    0): the part of an RMS ``values`` over a deterministic ``floor`` that adds in mean square."""
    d = describe([v * v - floor * floor for v in values])
    return tuple(float(np.sqrt(max(d[k], 0.0))) for k in ("mean", "ci_low", "ci_high"))


def _floor(base: dict[int, list[float]]) -> float:
    noiseless = base.get(NOISELESS, [])
    return float(np.sqrt(np.mean(np.square(noiseless)))) if noiseless else 0.0


def scalings(held: Path) -> list[dict]:
    """Per pair of :data:`SCALINGS` whose scenarios both ran (two runs each at least): the ratio
    of the noise's parts of the base's steady RMS attitude error, A / B, and its interval from
    the ends of the two (low A / high B to high A / low B; inf if B's reaches 0)."""
    base = ok_values(held, _BASE)
    floor = _floor(base)
    out = []
    for a, b, what, factor in SCALINGS:
        if min(len(base.get(a, [])), len(base.get(b, []))) >= 2:
            (ma, la, ha), (mb, lb, hb) = noise_part(base[a], floor), noise_part(base[b], floor)
            ratio = {"ratio": ma / mb, "ci_low": la / hb, "ci_high": ha / lb if lb else np.inf}
            out.append({"a": a, "b": b, "what": what, "factor": factor, **ratio})
    return out


def combinations(held: Path) -> list[dict]:
    """Per triple of :data:`COMBINED` whose scenarios all ran (two runs each at least): the
    noise's part of the base's error measured with both noises against its prediction from the
    two runs with one noise each, sqrt(a² + b²), with that prediction's interval from the ends
    of the two (conservative), and the measured part's own interval."""
    base = ok_values(held, _BASE)
    floor = _floor(base)
    out = []
    for c, state, torque in COMBINED:
        if min(len(base.get(s, [])) for s in (c, state, torque)) >= 2:
            parts = [noise_part(base[s], floor) for s in (c, state, torque)]
            predicted = [float(np.hypot(parts[1][k], parts[2][k])) for k in range(3)]
            out.append({"scenario": c, "state": state, "torque": torque,
                        "measured": parts[0], "predicted": tuple(predicted)})  # fmt: skip
    return out


def _ci(r: dict | None) -> str:
    return "-" if r is None else f"{r['ratio']:.3g} ({r['ci_low']:.3g}-{r['ci_high']:.3g})"


def _g(values: tuple[float, float, float]) -> str:
    mean, low, high = values
    return (
        f"{mean:.3g} ({low:.3g}-{high:.3g})" if np.isfinite(low) and low != high else f"{mean:.3g}"
    )


def markdown(rows: list[dict], scaled: list[dict], combined: list[dict] = ()) -> str:
    lines = [
        "| scenario | ok/runs | max base attitude held: mean (max) [deg] | free [deg] "
        "| rms_e_steady held / free | max_e_steady held / free | max wheel speed [rad/s] "
        "| max wheel torque [N m] | time at a limit [s] | base steady RMS attitude [deg] "
        "| of it the noise's [deg] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        held, free = r["held_attitude"], r["free_attitude"]
        lines.append(
            f"| {r['scenario']} | {r['ok']}/{r['runs']} | {held['mean']:.3g} (max "
            f"{r['held_attitude_max']:.3g}) | {free['mean']:.4g} | "
            f"{_ci(r['rms_e_steady'])} | {_ci(r['max_e_steady'])} | "
            f"{r['max_wheel_speed']:.3g} | {r['max_wheel_torque']:.3g} | "
            f"{r['wheel_limit_time']:.3g} | {_g(r[_BASE])} | {_g(r['noise_part'])} |"
        )
    if scaled:
        lines += ["", "| A ÷ B | what differs | the noise A / B | its square | the base's"
                  " error's noise part A / B |", "|---|---|---|---|---|"]  # fmt: skip
        for s in scaled:
            lines.append(f"| {s['a']} ÷ {s['b']} | {s['what']} | {s['factor']:g} | "
                         f"{s['factor'] ** 2:g} | {_ci(s)} |")  # fmt: skip
    if combined:
        lines += [
            "",
            "| scenario | = state noise of | + torque noise of | noise part measured [deg] "
            "| sqrt(a² + b²) [deg] | measured / predicted |",
            "|---|---|---|---|---|---|",
        ]
        for r in combined:
            ratio = r["measured"][0] / r["predicted"][0]
            lines.append(
                f"| {r['scenario']} | {r['state']} | {r['torque']} | {_g(r['measured'])} "
                f"| {_g(r['predicted'])} | {ratio:.3g} |"
            )
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> Path:
    """Three panels per scenario: the base's largest attitude change held and free (log), the
    end effector's steady RMS error held / free with its interval, the base's steady RMS
    attitude error held (geometric mean, 95 % interval)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12.0, 4.0))
    ax = fig.subplots(1, 3)
    s = np.array([r["scenario"] for r in rows])
    held = np.array([r["held_attitude"]["mean"] for r in rows])
    free = np.array([r["free_attitude"]["mean"] for r in rows])
    ax[0].semilogy(s, free, "s", color="C3", label="free floating (the paper)")
    ax[0].semilogy(s, held, "o", color="C0", label="held by the wheels")
    ax[0].set(xlabel="Table 1 scenario", ylabel="largest attitude change [deg] (mean of runs)",
              title="The base's attitude")  # fmt: skip
    ratios = [(x, r["rms_e_steady"]) for x, r in zip(s, rows, strict=True) if r["rms_e_steady"]]
    if ratios:
        x = np.array([x for x, _ in ratios])
        mid = np.array([r["ratio"] for _, r in ratios])
        err = [mid - [r["ci_low"] for _, r in ratios], [r["ci_high"] for _, r in ratios] - mid]
        ax[1].errorbar(x, mid, yerr=err, fmt="o", capsize=3, color="k")
    ax[1].axhline(1.0, color="0.5", lw=1, ls="--")
    ax[1].set_yscale("log")
    ax[1].set(xlabel="Table 1 scenario", ylabel="steady RMS |e|: held / free (95 % CI)",
              title="The end effector's steady error")  # fmt: skip
    g = np.array([r[_BASE] for r in rows])
    ax[2].errorbar(s, g[:, 0], yerr=[g[:, 0] - g[:, 1], g[:, 2] - g[:, 0]], fmt="o", capsize=3,
                   color="C0")  # fmt: skip
    ax[2].set_yscale("log")
    ax[2].set(xlabel="Table 1 scenario", ylabel="steady RMS attitude error [deg] (95 % CI)",
              title="The held base's steady error")  # fmt: skip
    for a in ax:
        a.set_xticks(range(9))
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize="small")
    return save_figure(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("held", type=Path, help="the held base's campaign --out folder")
    parser.add_argument("laws", type=Path, help="the laws' comparison campaign's --out folder")
    parser.add_argument("--figure", type=Path, help="also draw the comparison as this PNG")
    args = parser.parse_args(argv)
    for folder in (args.held, args.laws):
        if not (folder / CAMPAIGN_FILE).is_file():
            parser.error(f"{folder}: no {CAMPAIGN_FILE} there")
    rows = comparison(args.held, args.laws)
    print(markdown(rows, scalings(args.held), combinations(args.held)))
    if args.figure:
        plot(rows, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
