"""The configuration layer (``docs/architecture.md``): the :class:`Scenario` types, their one
validator, and their YAML files. Imports only the systems layer (for its constants and the
checks the systems define)."""

from ffsat_drake.config.checks import ConfigError, validate
from ffsat_drake.config.files import (
    MOVED_KEYS,
    ROBOTS,
    dump_scenarios,
    load_scenarios,
    paper_scenarios_file,
    scenario_from_dict,
    select,
)
from ffsat_drake.config.reading import read_yaml
from ffsat_drake.config.types import (
    COMPENSATIONS,
    SEED_BASE,
    CircleTrajectory,
    EndEffector,
    IoDecoupling,
    Kalman,
    LowPass,
    NoCompensation,
    OrientationTrajectory,
    Robot,
    Scenario,
    UniformNoise,
    compensation_name,
    default_simulator_config,
    scenario_to_dict,
    with_changes,
    with_trajectory,
)

__all__ = [
    "COMPENSATIONS",
    "MOVED_KEYS",
    "SEED_BASE",
    "CircleTrajectory",
    "ConfigError",
    "EndEffector",
    "IoDecoupling",
    "Kalman",
    "LowPass",
    "NoCompensation",
    "OrientationTrajectory",
    "ROBOTS",
    "Robot",
    "Scenario",
    "UniformNoise",
    "compensation_name",
    "default_simulator_config",
    "dump_scenarios",
    "load_scenarios",
    "paper_scenarios_file",
    "read_yaml",
    "scenario_from_dict",
    "scenario_to_dict",
    "select",
    "validate",
    "with_changes",
    "with_trajectory",
]
