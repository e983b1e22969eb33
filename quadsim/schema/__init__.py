"""Scenario schema (pydantic v2): every field with its unit and range, unknown keys rejected."""

from .controllers import ControllerSpec, FBLSpec, FOSMCSpec, OuterLoopSpec, SMCSpec
from .loading import load_scenario, scenario_from_dict
from .scenario import Scenario
from .vehicle import PlantSpec, VehicleSpec

__all__ = [
    "ControllerSpec",
    "FBLSpec",
    "FOSMCSpec",
    "OuterLoopSpec",
    "PlantSpec",
    "SMCSpec",
    "Scenario",
    "VehicleSpec",
    "load_scenario",
    "scenario_from_dict",
]
