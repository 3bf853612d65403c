"""Pydantic schemas of the study file (frozen, extra keys forbidden, unit suffixes in names)."""

from hevstudy.schemas.cells import AffineCell, CellModel, PolynomialCell, TabulatedCell
from hevstudy.schemas.components import (
    Battery,
    Charger,
    Component,
    ElectricMachine,
    Engine,
    EngineGenerator,
    FinalDrive,
    Gearbox,
    Supercapacitor,
    TorqueLimits,
)
from hevstudy.schemas.economy import Charging, Performance, Prices
from hevstudy.schemas.losses import EfficiencyMap, LossModel, QuadraticLoss, WillansLoss
from hevstudy.schemas.study import BusLine, CycleSpec, Parking, Solver, Study, Sweep
from hevstudy.schemas.vehicle import CoastDown, DragArea, EquivalentMass, Inertias, Vehicle

__all__ = [
    "AffineCell",
    "Battery",
    "BusLine",
    "CellModel",
    "Charger",
    "Charging",
    "CoastDown",
    "Component",
    "CycleSpec",
    "DragArea",
    "EfficiencyMap",
    "ElectricMachine",
    "Engine",
    "EngineGenerator",
    "EquivalentMass",
    "FinalDrive",
    "Gearbox",
    "Inertias",
    "LossModel",
    "Parking",
    "Performance",
    "PolynomialCell",
    "Prices",
    "QuadraticLoss",
    "Solver",
    "Study",
    "Supercapacitor",
    "Sweep",
    "TabulatedCell",
    "TorqueLimits",
    "Vehicle",
    "WillansLoss",
]
