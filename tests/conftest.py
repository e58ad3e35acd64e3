"""Fixtures shared by the test modules."""

from __future__ import annotations

import signal
import time

import pytest
from robot_models import planar_4r_prismatic_urdf

from ffsat_drake.config import load_scenarios


@pytest.fixture(scope="session")
def paper():
    """The paper's nine scenarios (Table 1), by id. Scenarios are values: a test that needs a
    variant makes one (``config.with_changes``, ``dataclasses.replace``), never mutates these."""
    return load_scenarios()


@pytest.fixture
def interruptible():
    """The test's subprocesses start with Ctrl-C (SIGINT) at its default action, as from a
    terminal, even when pytest itself inherited it ignored (a shell starts a background job so:
    ``pytest &``, ``nohup``), which a subprocess would inherit: the interrupt tests need it."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture
def wait_for():
    """``wait_for(condition, process, what=..., timeout=600)``: returns once ``condition()``
    holds while the subprocess ``process`` still runs; fails the test if the process ends first
    or nothing happens within ``timeout`` s (generous: a loaded 2-core machine). The interrupt
    tests wait on their condition with it, not on a count of polls."""

    def wait(condition, process, *, what: str, timeout: float = 600.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if process.poll() is not None:
                _, stderr = process.communicate()
                pytest.fail(
                    f"the process ended (code {process.returncode}) before {what}: {stderr}"
                )
            if time.monotonic() > deadline:
                process.kill()
                process.communicate()
                pytest.fail(f"no {what} within {timeout:g} s")
            time.sleep(0.02)

    return wait


@pytest.fixture(scope="session")
def planar_4r_file(tmp_path_factory):
    """The test-only 4-joint model (``robot_models``) as a URDF file."""
    path = tmp_path_factory.mktemp("models") / "planar_4r.urdf"
    path.write_text(planar_4r_prismatic_urdf(), encoding="utf-8")
    return path
