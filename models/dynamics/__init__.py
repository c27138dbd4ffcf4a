"""Analytical marine-vehicle dynamics (Fossen): BlueROV2 Heavy (6-DOF) and Blueboat (3-DOF)."""

from models.dynamics.blueboat import Blueboat, BlueboatParams
from models.dynamics.bluerov2 import BlueROV2Heavy, BlueROV2Params
from models.dynamics.environment import FORCING_DIM, Environment, calm
from models.dynamics.integrate import CONTROL_DT, TRUTH_DT, rk4_step, simulate, simulate_truth
from models.dynamics.macros import PLATFORMS, Macro, MacroSet, macro_set, make_vehicle
from models.dynamics.vehicle import Vehicle

__all__ = [
    "Blueboat",
    "BlueboatParams",
    "BlueROV2Heavy",
    "BlueROV2Params",
    "Environment",
    "FORCING_DIM",
    "calm",
    "CONTROL_DT",
    "TRUTH_DT",
    "rk4_step",
    "simulate",
    "simulate_truth",
    "PLATFORMS",
    "Macro",
    "MacroSet",
    "macro_set",
    "make_vehicle",
    "Vehicle",
]
