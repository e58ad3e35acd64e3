"""Regenerates the README's pictures in docs/images/:

- ``fig_xy_trajectory.png`` and ``fig_errors_scenario_4.png``: from a default run of scenarios 0,
  4 and 8 (``ffsat_drake.run``; 100 s each, about a minute or two on 2 cores);
- ``satellite_3d.png``: a headless Chromium screenshot of the Meshcat replay of scenario 0
  (``ffsat_drake.animation``, ``ffsat_drake.extras.browser``; needs Debian's ``chromium``).

Usage: ``python docs/make_images.py [--duration S]`` (default 100 s, the paper's length).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
from pathlib import Path

from ffsat_drake import animation
from ffsat_drake.config import load_scenarios
from ffsat_drake.extras import browser
from ffsat_drake.run import run

IMAGES = Path(__file__).resolve().parent / "images"
WINDOW = (1280, 800)  # the 3D still [px]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=100.0, help="simulated seconds (100)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    args = parser.parse_args(argv)
    IMAGES.mkdir(parents=True, exist_ok=True)
    paper = load_scenarios()
    scenarios = [dataclasses.replace(paper[i], duration=args.duration) for i in (0, 4, 8)]
    with tempfile.TemporaryDirectory(prefix="ffsat_images_") as tmp:
        out = Path(tmp)
        _, ok = run(scenarios=scenarios, out=out, jobs=args.jobs)
        if not ok:
            print("a scenario failed: no pictures written", file=sys.stderr)
            return 1
        for name in ("fig_xy_trajectory.png", "fig_errors_scenario_4.png"):
            shutil.copyfile(out / name, IMAGES / name)
            print(f"wrote {IMAGES / name}")
        page = animation.record_animation(scenarios[0], out / "scenario_0.html")
        # The still shows the recording paused 15 s in, when the end effector has reached the
        # circle.
        browser.screenshot_html(
            page, IMAGES / "satellite_3d.png", window_size=WINDOW, recording_time=15.0
        )
        print(f"wrote {IMAGES / 'satellite_3d.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
