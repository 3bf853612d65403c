"""A FASTSim 3 vehicle file (``fastsim.Vehicle.to_yaml()``) as a commented hevstudy study file.

Every value written says which FASTSim field it comes from (``# fastsim: PATH``, PATH being the
field's place in the vehicle file) or why it is assumed (``# assumed, because ...``). FASTSim's
hybrids (``pt_type: HEV``) become hevstudy's parallel topology; conventional and battery-
electric vehicles have no hevstudy topology and are refused (docs/import.md). The importer
reads the file only: it does not import fastsim.

References
----------
FASTSim 3.1.0 (NREL, Apache-2.0): fastsim-core, ``vehicle/powertrain/*.rs`` for the meaning of
the fields: fuel power ``(P_out + P_aux) / eta(P_out / P_max)``, at least ``pwr_idle_fuel``;
machine electrical power ``P_mech / eta(|P_mech| / P_max)`` motoring, ``P_mech eta`` generating;
battery chemical power ``P / eta`` discharging, ``P eta`` charging.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hevstudy.errors import ConfigError
from hevstudy.files import read_regular_file
from hevstudy.schemas.load import (
    MAX_STUDY_FILE_BYTES,
    StrictLoader,
    YamlRefused,
    build_study,
    check_yaml_structure,
    load_yaml_text,
    refused,
)

#: the FASTSim release whose file format this importer reads [-]
FASTSIM_VERSION = "3.1.0"

#: the names FASTSim gives its powertrain variants (short serde names and the Rust type names)
HYBRID = ("HEV", "HybridElectricVehicle")
CONVENTIONAL = ("Conv", "ConventionalVehicle")
ELECTRIC = ("BEV", "BatteryElectricVehicle")

#: FASTSim 3.1.0's gravitational acceleration [m/s^2]: its rolling-resistance energy over UDDS
#: for the Prius, energy_rr_joules / (mass_kilograms x wheel_rr_coef x dist_meters) = 9.8000
#: (measured with fastsim 3.1.0, SimDrive.walk())
FASTSIM_GRAVITY_MPS2 = 9.8
#: FASTSim 3.1.0's air density in a drive simulation [kg/m^3]: air_properties::get_density_air
#: at its default elevation 180 m and 22 C (the NASA standard-atmosphere formula it cites);
#: measured with fastsim 3.1.0 on the Prius: its drag energy over UDDS and over HWFET /
#: (1/2 c_d A sum(v_mean^3 dt)) = 1.1728477 both (the vehicle state's 1.2 is not used)
FASTSIM_AIR_DENSITY_KG_PER_M3 = 1.1728477
#: energy of a US gallon of gasoline equivalent (EPA; fastsim-2's kwh_per_gge) [MJ/L]:
#: 33.7 kWh x 3.6 MJ/kWh / 3.785411784 L. FASTSim 3.1.0's Prius burns 14.256 MJ over UDDS's
#: 11.990 km: 3.7097 L/100 km by this factor, the figure issue 23 quotes
GGE_MJ_PER_L = 33.7 * 3.6 / 3.785411784
#: lower heating value of gasoline when the file gives none [MJ/kg]: the specific energy of
#: FASTSim 3.1.0's own gasoline vehicle (2012_Ford_Fusion.yaml, fs.specific_energy_joules_per_kilogram)
GASOLINE_LHV_MJ_PER_KG = 43.2
#: the equivalent pack's open-circuit voltage: FASTSim's battery has no voltage [V]
PACK_VOLTAGE_V = 200.0
#: power-fraction samples per unit of the fits [-]
FIT_SAMPLES = 400


class FastsimLoader(StrictLoader):
    """hevstudy's strict YAML loader, reading a YAML tag (``!HEV {...}``, serde_yaml's form of
    an externally tagged enum) as the one-key mapping FASTSim writes otherwise (``HEV: {...}``)."""


def _tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Any:
    if isinstance(node, yaml.MappingNode):
        value: Any = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        if node.value == "":
            return suffix  # a unit variant written as a bare tag
        # the scalar as if untagged: "!Constant 0.98" holds the number 0.98
        tag = loader.resolve(yaml.ScalarNode, node.value, (True, False))
        value = loader.construct_object(
            yaml.ScalarNode(tag, node.value, node.start_mark, node.end_mark)
        )
    return {suffix: value}


FastsimLoader.add_multi_constructor("!", _tagged)


@dataclass(frozen=True)
class Fit:
    """A quadratic loss ``c0 + c1 P + c2 P^2`` fitted to an efficiency curve, and its error.

    ``rms_points`` is the RMS efficiency error over the fitted power fractions, ``over_points``
    the largest over-estimate of the efficiency (the fit rating the machine better than its
    data) at power fraction ``over_at``, ``under_points`` the largest under-estimate [points].
    """

    c0_w: float
    c1: float
    c2_per_w: float
    rms_points: float
    over_points: float
    over_at: float
    under_points: float
    lo: float
    hi: float

    def errors(self) -> str:
        return (
            f"efficiency error over power fractions {self.lo:g}..{self.hi:g}: RMS "
            f"{self.rms_points:.2f} points, at most {self.over_points:.2f} points above the data "
            f"(at {self.over_at:+.3g}), {self.under_points:.2f} below"
        )


class _File:
    """The vehicle file being read: typed access by field path, errors naming file and path."""

    def __init__(self, name: str) -> None:
        self.name = name

    def fail(self, path: str, message: str, hint: str | None = None) -> ConfigError:
        return ConfigError(message, file=self.name, path=path, hint=hint)

    def get(self, node: Any, path: str, key: str) -> Any:
        if not isinstance(node, dict):
            raise self.fail(path, f"expected a mapping, got {_kind(node)}")
        if key not in node:
            raise self.fail(_join(path, key), "missing field (not a FASTSim 3 vehicle file?)")
        return node[key]

    def num(self, node: Any, path: str, key: str, *, positive: bool = True) -> float:
        v = self.get(node, path, key)
        where = _join(path, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(where, f"expected a number, got {_kind(v)}")
        if not math.isfinite(v) or (positive and v <= 0):
            raise self.fail(where, f"expected a {'positive ' if positive else ''}number, got {v}")
        return float(v)

    def fraction(self, node: Any, path: str, key: str) -> float:
        v = self.num(node, path, key, positive=False)
        if not 0 <= v <= 1:
            raise self.fail(_join(path, key), f"expected a fraction in [0, 1], got {v}")
        return v

    def variant(self, node: Any, path: str) -> tuple[str, Any]:
        """(name, body) of an externally tagged enum: ``{Name: body}`` or a bare ``Name``."""
        if isinstance(node, str):
            return node, None
        if isinstance(node, dict) and len(node) == 1:
            ((name, body),) = node.items()
            return str(name)[:80], body
        raise self.fail(path, f"expected one FASTSim variant (Name: ...), got {_kind(node)}")

    def efficiency(self, node: Any, path: str) -> float:
        """A constant efficiency: a number or ``Constant: number``."""
        if isinstance(node, dict):
            name, body = self.variant(node, path)
            if name != "Constant":
                raise self.fail(
                    _join(path, name),
                    f"a {name} efficiency is not imported: only a constant efficiency",
                    hint="replace it by its typical value (Constant: 0.98)",
                )
            node, path = body, _join(path, name)
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise self.fail(path, f"expected an efficiency, got {_kind(node)}")
        if not (math.isfinite(node) and 0 < node <= 1):
            raise self.fail(path, f"expected an efficiency in (0, 1], got {node}")
        return float(node)

    def curve(self, node: Any, path: str) -> tuple[np.ndarray, np.ndarray]:
        """(power fraction, efficiency) of a 1-D FASTSim interpolator, linear in between:
        ``{data: {grid: [x], values: y}, strategy: Linear}`` (3.1; an array as a list or as
        ``{v, dim, data}``) or ``{x: [...], f_x: [...]}`` (3.0, possibly under ``Interp1D:``)."""
        if (
            isinstance(node, dict)
            and len(node) == 1
            and next(iter(node)) in ("Interp1D", "Interp1")
        ):
            name, node = next(iter(node.items()))
            path = _join(path, name)
        if not isinstance(node, dict):
            raise self.fail(path, f"expected an interpolator, got {_kind(node)}")
        if "data" in node:
            data = self.get(node, path, "data")
            grid = self.get(data, _join(path, "data"), "grid")
            if not isinstance(grid, list) or len(grid) != 1:
                raise self.fail(_join(path, "data.grid"), "expected one grid (a 1-D interpolator)")
            x = self._array(grid[0], _join(path, "data.grid[0]"))
            y = self._array(
                self.get(data, _join(path, "data"), "values"), _join(path, "data.values")
            )
        else:
            x = self._array(self.get(node, path, "x"), _join(path, "x"))
            y = self._array(self.get(node, path, "f_x"), _join(path, "f_x"))
        strategy = node.get("strategy", "Linear")
        if strategy != "Linear":
            raise self.fail(
                _join(path, "strategy"),
                f"interpolation strategy {str(strategy)[:60]!r} is not imported: only Linear",
            )
        if x.size != y.size or x.size < 2:
            raise self.fail(
                path, f"grid has {x.size} points and values {y.size}: expected equal, >= 2"
            )
        if np.any(np.diff(x) <= 0) or x[0] < 0:
            raise self.fail(path, "the power fractions must increase from >= 0")
        if np.any(y <= 0) or np.any(y > 1):
            raise self.fail(path, "the efficiencies must lie in (0, 1]")
        if x[-1] < 1:
            raise self.fail(path, f"the power fractions end at {x[-1]:g}: expected them to reach 1")
        return x, y

    def _array(self, node: Any, path: str) -> np.ndarray:
        if isinstance(node, dict) and "data" in node:
            node = node["data"]
        if not isinstance(node, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in node
        ):
            raise self.fail(path, "expected a list of numbers")
        a = np.asarray(node, dtype=float)
        if not np.all(np.isfinite(a)):
            raise self.fail(path, "expected finite numbers")
        return a


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (~)"
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(value), f"a {type(value).__name__}"
    )


def read_vehicle(path: str | Path) -> dict[str, Any]:
    """A FASTSim 3 vehicle file as a mapping; ConfigError naming the file for anything that is
    not YAML or not a vehicle (bounded as a study file is read)."""
    return _read(path)[0]


def _read(path: str | Path) -> tuple[dict[str, Any], str]:
    """``read_vehicle`` and the sha256 of the file's bytes."""
    file = str(path)
    raw = read_regular_file(path, max_bytes=MAX_STUDY_FILE_BYTES, what="a FASTSim vehicle file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError(
            "not UTF-8 text, expected a FASTSim vehicle YAML file", file=file
        ) from None
    if "\x00" in text or not text.strip():
        raise ConfigError(
            "expected a FASTSim vehicle YAML file (name, pt_type, chassis, ...)", file=file
        )
    check_yaml_structure(text, file)
    try:
        data = yaml.load(text, Loader=FastsimLoader)  # a SafeLoader: builds no Python objects
    except YamlRefused as exc:
        raise refused(exc, file) from None
    except yaml.YAMLError:
        load_yaml_text(text, file)  # raises the study loader's message, with the line
        raise ConfigError("invalid YAML", file=file) from None
    if not isinstance(data, dict) or "pt_type" not in data:
        raise ConfigError(
            f"the top level is {_kind(data)} without pt_type: not a FASTSim 3 vehicle file",
            file=file,
            hint="export the vehicle with fastsim.Vehicle.to_yaml() (FASTSim 3)",
        )
    return data, hashlib.sha256(raw).hexdigest()


# -------------------------------------------------------------------------------------------
# fits: FASTSim's efficiency-vs-power-fraction curves as hevstudy's quadratic losses
# -------------------------------------------------------------------------------------------


def _fractions(x: np.ndarray) -> np.ndarray:
    """Power fractions to fit on: a uniform grid from the first positive breakpoint to 1, with
    the breakpoints (a machine at zero output has no efficiency to fit)."""
    lo = float(x[x > 0][0])
    return np.union1d(np.linspace(lo, 1.0, FIT_SAMPLES + 1), x[(x >= lo) & (x <= 1)])


def _lsq(p: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """``c0 + c1 P + c2 P^2`` closest to ``target`` in weighted least squares with c0, c2 >= 0
    (no loss below zero at zero power; convex in power)."""
    from scipy.optimize import lsq_linear

    a = np.column_stack([np.ones_like(p), p, p * p])
    scale = np.array([1.0, 1.0 / np.max(np.abs(p)), 1.0 / np.max(p * p)])  # conditioning
    res = lsq_linear(
        (a * scale) * weight[:, None],
        target * weight,
        bounds=([0.0, -np.inf, 0.0], [np.inf, np.inf, np.inf]),
    )
    return np.asarray(res.x) * scale


def _fit_result(c: np.ndarray, f: np.ndarray, eta: np.ndarray, eta_fit: np.ndarray) -> Fit:
    err = eta_fit - eta
    k = int(np.argmax(err))
    return Fit(
        c0_w=float(c[0]),
        c1=float(c[1]),
        c2_per_w=float(c[2]),
        rms_points=float(100 * np.sqrt(np.mean(err * err))),
        over_points=float(max(100 * err[k], 0.0)),
        over_at=float(f[k]),
        under_points=float(max(-100 * np.min(err), 0.0)),
        lo=float(np.min(f)),
        hi=float(np.max(f)),
    )


def fit_engine(x: np.ndarray, eta: np.ndarray, p_max_w: float, idle_fuel_w: float) -> Fit:
    """Fuel power minus output power of a FASTSim fuel converter as ``c0 + c1 P + c2 P^2`` [W].

    FASTSim's fuel power at output P is ``max(P / eta(P / P_max), P_idle)`` (aux power on the
    engine left out: hevstudy's auxiliary load is electrical). The fit is least squares in
    efficiency points over the power fractions from the first positive breakpoint to 1
    (weights ``P / F^2``, the efficiency's sensitivity to the fuel power F), c0, c2 >= 0.
    """
    f = _fractions(x)
    p = f * p_max_w
    e = np.interp(f, x, eta)
    fuel = np.maximum(p / e, idle_fuel_w)
    c = _lsq(p, fuel - p, p / fuel**2)
    fit_fuel = p + c[0] + c[1] * p + c[2] * p * p
    return _fit_result(c, f, p / fuel, p / fit_fuel)


def fit_machine(x: np.ndarray, eta: np.ndarray, p_max_w: float) -> Fit:
    """Electrical minus mechanical power of a FASTSim electric machine as ``c0 + c1 P + c2 P^2``
    in the signed mechanical power P [W], motoring and generating.

    FASTSim's loss is ``|P| (1/eta - 1)`` motoring and ``|P| (1 - eta)`` generating with
    ``eta(|P| / P_max)``: proportional to |P|, with a kink at 0 that one quadratic cannot
    follow. The fit is least squares in efficiency points over the power fractions of both
    directions (weights ``P / (P + L)^2`` motoring, ``1 / |P|`` generating), c0, c2 >= 0.
    """
    pos = _fractions(x)
    f = np.concatenate([-pos[::-1], pos])
    p = f * p_max_w
    e = np.interp(np.abs(f), x, eta)
    loss = np.where(p > 0, p * (1.0 / e - 1.0), -p * (1.0 - e))
    weight = np.where(p > 0, p / (p + loss) ** 2, 1.0 / np.abs(p))
    c = _lsq(p, loss, weight)
    fl = c[0] + c[1] * p + c[2] * p * p
    eta_fit = np.where(p > 0, p / (p + fl), (-p - fl) / -p)
    return _fit_result(c, f, e, eta_fit)


def fit_pack_resistance(eta: float, p_range_w: float, voltage_v: float) -> tuple[float, Fit]:
    """Series resistance [Ohm] of a constant-OCV pack whose loss ``R P^2 / U^2`` follows
    FASTSim's constant one-way efficiency ``eta`` (loss ``k |P|``, k = 1/eta - 1 discharging,
    1 - eta charging) in least squares in efficiency points over terminal powers up to
    ``p_range_w`` [W] both ways: ``R / U^2 = sum(k |P|) / sum(P^2)``."""
    pos = np.linspace(p_range_w / FIT_SAMPLES, p_range_w, FIT_SAMPLES)
    p = np.concatenate([-pos[::-1], pos])
    k = np.where(p > 0, 1.0 / eta - 1.0, 1.0 - eta)
    a = float(np.sum(k * np.abs(p)) / np.sum(p * p))
    loss = a * p * p
    eta_fit = np.where(p > 0, p / (p + loss), (-p - loss) / -p)
    data = np.full(p.shape, eta)
    return a * voltage_v**2, _fit_result(np.array([0.0, 0.0, a]), p / p_range_w, data, eta_fit)


# -------------------------------------------------------------------------------------------
# the study file, written line by line with its comments
# -------------------------------------------------------------------------------------------


class _Out:
    """YAML lines, each value with its provenance comment."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.keys: list[str] = []  # the open sections, one per indent level
        #: study field path -> the FASTSim field it comes from (for errors)
        self.origin: dict[str, str] = {}

    def comment(self, text: str, indent: int = 0) -> None:
        for line in text.splitlines() or [""]:
            self.lines.append(f"{'  ' * indent}# {line}".rstrip())

    def section(self, indent: int, key: str, why: str | None = None) -> None:
        self.keys[indent:] = [key]
        self.lines.append(f"{'  ' * indent}{key}:" + (f"  # {why}" if why else ""))

    def value(self, indent: int, key: str, value: Any, why: str) -> None:
        m = re.match(r"fastsim: ([A-Za-z_][A-Za-z_0-9.]*)", why)
        if m:
            self.origin[".".join([*self.keys[:indent], key])] = m.group(1).rstrip(".")
        self.lines.append(f"{'  ' * indent}{key}: {_yaml(value)}  # {why}")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def _yaml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return (
            format(value, ".10g") if value != int(value) or abs(value) >= 1e15 else f"{value:.1f}"
        )
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a YAML string
    if isinstance(value, list):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__}")


def _slug(name: str) -> str:
    s = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    return ("fastsim-" + s)[:100] or "fastsim-vehicle"


@dataclass(frozen=True)
class ImportedStudy:
    """The study text and what the import measured (for the CLI's summary)."""

    text: str
    name: str
    powertrain: str
    fits: dict[str, Fit]


#: DP grid of the imported study: SOC points and motor-power points (see ``_solver``)
DP_SOC_POINTS = 1201
DP_CONTROL_POINTS = 201
#: measured on the imported 2016 Prius (docs/import.md): UDDS 3.01235 / 3.01219 / 3.01209 and
#: HWFET 3.20924 / 3.20898 / 3.20891 L/100 km at 401 x 101 / 1201 x 201 / 2401 x 401


def import_fastsim(path: str | Path, *, cycle: str = "udds") -> ImportedStudy:
    """The commented study file of the FASTSim 3 vehicle file ``path``, solved charge-
    sustaining by DP on the shipped cycle ``cycle``. ConfigError (file, FASTSim field path)
    for a file that is not a FASTSim vehicle, a powertrain hevstudy has no topology for, or a
    missing or out-of-range field."""
    file = str(path)
    data, sha256 = _read(path)
    src = _File(file)
    pt_name, pt = src.variant(data["pt_type"], "pt_type")
    where = f"pt_type.{pt_name}"
    if pt_name in CONVENTIONAL or pt_name in ELECTRIC:
        kind = "a conventional vehicle" if pt_name in CONVENTIONAL else "a battery-electric vehicle"
        raise src.fail(
            where,
            f"{kind} (FASTSim powertrain {pt_name}) has no hevstudy topology: hevstudy models "
            "hybrids only, series (engine-generator, motor, buffer) and parallel (engine and "
            "motor on one shaft, battery)",
            hint="import a FASTSim hybrid (pt_type: HEV)",
        )
    if pt_name not in HYBRID:
        raise src.fail(
            where,
            f"unknown FASTSim powertrain {pt_name[:60]!r}: expected HEV (imported), Conv or "
            "BEV (refused)",
        )
    out = _Out()
    fits = _write(out, src, data, pt, where, cycle, Path(file).name, sha256)
    text = out.text()
    study = load_yaml_text(text, file)
    try:
        build_study(study, file=None)
    except ConfigError as exc:
        raise ConfigError(
            f"hevstudy refuses the value it gives to {exc.path}: {exc.detail}",
            file=file,
            path=out.origin.get(str(exc.path), where),
            hint="a value outside hevstudy's plausibility bounds (hevstudy schema)",
        ) from None
    return ImportedStudy(text, str(study["name"]), pt_name, fits)


def _write(
    out: _Out,
    src: _File,
    data: dict[str, Any],
    pt: Any,
    where: str,
    cycle: str,
    file_name: str,
    sha256: str,
) -> dict[str, Fit]:
    name = src.get(data, "", "name")
    if not isinstance(name, str) or not name.strip():
        raise src.fail("name", f"expected the vehicle's name, got {_kind(name)}")
    chassis = src.get(data, "", "chassis")
    fc = src.get(pt, where, "fc")
    em = src.get(pt, where, "em")
    res = src.get(pt, where, "res")
    tx = src.get(pt, where, "transmission")
    w_fc, w_em, w_res, w_tx = (f"{where}.{k}" for k in ("fc", "em", "res", "transmission"))

    mass = src.get(data, "", "mass_kilograms")
    if mass is None:
        raise src.fail(
            "mass_kilograms",
            "empty (~): FASTSim derives the mass from the components when it initialises the "
            "vehicle; this importer needs the vehicle's mass",
            hint="write the file with fastsim.Vehicle.to_yaml() after loading it, or give mass_kilograms",
        )
    mass = src.num(data, "", "mass_kilograms")
    p_fc = src.num(fc, w_fc, "pwr_out_max_watts")
    p_em = src.num(em, w_em, "pwr_out_max_watts")
    energy = src.num(res, w_res, "energy_capacity_joules")
    soc_lo = src.fraction(res, w_res, "min_soc")
    soc_hi = src.fraction(res, w_res, "max_soc")
    if soc_lo >= soc_hi:
        raise src.fail(f"{w_res}.min_soc", f"min_soc {soc_lo} is not below max_soc {soc_hi}")
    eta_res = src.efficiency(src.get(res, w_res, "eff_interp"), f"{w_res}.eff_interp")
    p_res = src.num(res, w_res, "pwr_out_max_watts")
    eta_tx = src.efficiency(src.get(tx, w_tx, "eff_interp"), f"{w_tx}.eff_interp")
    idle_fuel = src.num(fc, w_fc, "pwr_idle_fuel_watts", positive=False)
    if idle_fuel < 0:
        raise src.fail(f"{w_fc}.pwr_idle_fuel_watts", f"expected >= 0, got {idle_fuel}")
    fc_key = "eff_interp_from_pwr_out"
    fx, fe = src.curve(src.get(fc, w_fc, fc_key), f"{w_fc}.{fc_key}")
    em_key = "eff_interp_achieved" if "eff_interp_achieved" in em else "eff_interp_fwd"
    mx, me = src.curve(src.get(em, w_em, em_key), f"{w_em}.{em_key}")
    aux = src.num(data, "", "pwr_aux_base_watts", positive=False)
    if aux < 0:
        raise src.fail("pwr_aux_base_watts", f"expected >= 0, got {aux}")

    fe_fit = fit_engine(fx, fe, p_fc, idle_fuel)
    em_fit = fit_machine(mx, me, p_em)
    # the battery serves the motor and the auxiliary load: its power range is theirs
    p_batt = p_em / float(me[-1]) + aux
    r_pack, res_fit = fit_pack_resistance(eta_res, p_batt, PACK_VOLTAGE_V)
    u = PACK_VOLTAGE_V

    fs = pt.get("fs") if isinstance(pt, dict) else None
    lhv_j = fs.get("specific_energy_joules_per_kilogram") if isinstance(fs, dict) else None

    o = out
    o.comment(
        f"Imported from the FASTSim 3 vehicle file {file_name} (sha256 {sha256[:16]}...) by\n"
        "`hevstudy import fastsim` (docs/import.md). Each value says where it comes from:\n"
        '"fastsim: PATH" is the field at PATH in that file; "assumed, because ..." is a\n'
        "choice the file does not make. FASTSim models every hybrid as parallel (engine and\n"
        "motor on one shaft through one transmission) with speed-independent efficiencies\n"
        "over the power fraction P / P_max; so does this study: one gear, losses with one\n"
        "speed point (speed-independent), fitted to FASTSim's curves.\n"
        "Loss models: kind quadratic with one speed point, because FASTSim's efficiencies\n"
        "depend on the power fraction only: a quadratic in power per speed is hevstudy's one\n"
        "form that is a function of power alone (an efficiency_map needs a speed x torque\n"
        "grid FASTSim does not have, and hevstudy mirrors an engine map into generating; a\n"
        "Willans line is affine in power). The fits are least squares in efficiency points\n"
        "over the power fractions; their errors are given beside each. FASTSim's motor loses a\n"
        "share of |P| (a kink at zero power): one quadratic cannot follow it (see the motor).\n"
        "Not imported: the rule-based controller (pt_cntrl, replaced by the DP's optimum),\n"
        "the engine's power ramp (fc.pwr_out_max_init_watts, fc.pwr_ramp_lag_seconds), the fuel\n"
        "storage (fs: tank, fuel power limit), thermal models (thrml, cabin, hvac), the\n"
        "traction limit (chassis.wheel_fric_coef, drive axle, centre of gravity), the\n"
        "component masses (the vehicle's mass_kilograms holds them), sim_params."
    )
    o.value(0, "name", _slug(name), "fastsim: name")
    o.value(
        0,
        "description",
        f"FASTSim 3 vehicle {name[:80]!s} ({file_name[:80]}), charge-sustaining by DP",
        "fastsim: name",
    )
    o.value(
        0,
        "topology",
        "parallel",
        f"fastsim: {where} (FASTSim's hybrid: engine and motor on one shaft)",
    )
    o.value(
        0,
        "method",
        "dp",
        "assumed, because every size is FASTSim's (fixed): the DP gives the optimal energy management",
    )
    o.section(0, "vehicle", "fastsim: chassis and the top level (the body)")
    o.value(
        1,
        "mass_kg",
        mass,
        "fastsim: mass_kilograms (the whole vehicle with cargo; the components carry no mass of their own here)",
    )
    o.section(1, "aero", "fastsim: chassis")
    o.value(
        2, "kind", "drag_area", "fastsim: chassis.drag_coef, chassis.frontal_area_square_meters"
    )
    o.value(
        2,
        "drag_coefficient",
        src.num(chassis, "chassis", "drag_coef"),
        "fastsim: chassis.drag_coef",
    )
    o.value(
        2,
        "frontal_area_m2",
        src.num(chassis, "chassis", "frontal_area_square_meters"),
        "fastsim: chassis.frontal_area_square_meters",
    )
    o.value(
        1,
        "rolling_resistance_coefficient",
        src.num(chassis, "chassis", "wheel_rr_coef", positive=False),
        "fastsim: chassis.wheel_rr_coef",
    )
    o.value(
        1,
        "wheel_radius_m",
        src.num(chassis, "chassis", "wheel_radius_meters"),
        "fastsim: chassis.wheel_radius_meters",
    )
    i_wheel = src.num(chassis, "chassis", "wheel_inertia_kilogram_square_meters", positive=False)
    n_wheels = src.num(chassis, "chassis", "num_wheels")
    o.section(1, "rotating_inertia", "fastsim: chassis")
    o.value(
        2,
        "kind",
        "inertias",
        "fastsim: chassis.wheel_inertia_kilogram_square_meters (FASTSim charges the wheels' inertia only)",
    )
    o.value(
        2,
        "wheels_kgm2",
        i_wheel * n_wheels,
        f"fastsim: chassis.wheel_inertia_kilogram_square_meters x chassis.num_wheels ({i_wheel:g} x {n_wheels:g})",
    )
    o.value(
        1,
        "auxiliary_power_w",
        aux,
        f"fastsim: pwr_aux_base_watts (an electrical load; aux_cntrl {_aux_control(pt)})",
    )
    o.value(
        1,
        "air_density_kg_per_m3",
        FASTSIM_AIR_DENSITY_KG_PER_M3,
        "assumed, because the density is FASTSim's simulation's, not the vehicle's: FASTSim 3.1.0's at 180 m, 22 C",
    )
    o.value(
        1,
        "gravity_mps2",
        FASTSIM_GRAVITY_MPS2,
        "assumed, because FASTSim's is a constant, not a field: 9.8 in FASTSim 3.1.0's rolling resistance",
    )
    o.value(
        1,
        "source",
        f"FASTSim {FASTSIM_VERSION} vehicle file {file_name[:100]}",
        "fastsim: the file imported",
    )

    o.section(0, "components", f"fastsim: {where}")
    # engine
    o.section(1, "engine", f"fastsim: {w_fc}")
    o.value(2, "type", "engine", f"fastsim: {w_fc} (fuel converter)")
    o.value(2, "source", f"FASTSim {w_fc} of {file_name[:100]}", f"fastsim: {w_fc}")
    o.value(2, "max_power_kw", p_fc / 1e3, f"fastsim: {w_fc}.pwr_out_max_watts / 1000")
    o.value(
        2,
        "idle_speed_rpm",
        0.0,
        "assumed, because FASTSim's engine has no speed: it may run whenever the vehicle moves",
    )
    o.value(
        2,
        "start_penalty_g",
        0.0,
        "assumed, because FASTSim burns no fuel to start (its fc_min_time_on is a rule of its controller)",
    )
    _loss(
        o,
        fe_fit,
        f"fastsim: {w_fc}.{fc_key} (fuel = max(P / eta(P / P_max), pwr_idle_fuel_watts = {idle_fuel:g} W))",
        "fuel power minus output power",
    )
    # motor
    o.section(1, "motor", f"fastsim: {w_em}")
    o.value(2, "type", "electric_machine", f"fastsim: {w_em} (electric machine)")
    o.value(2, "source", f"FASTSim {w_em} of {file_name[:100]}", f"fastsim: {w_em}")
    o.value(
        2, "max_power_kw", p_em / 1e3, f"fastsim: {w_em}.pwr_out_max_watts / 1000 (both directions)"
    )
    o.comment(
        "FASTSim's loss is a share of |P| (a kink at zero power) that one quadratic in signed\n"
        "power cannot follow: the fit misses at low power in both directions and is high\n"
        "or low elsewhere; a model with separate motoring and generating branches would\n"
        "follow it (docs/import.md).",
        2,
    )
    _loss(o, em_fit, f"fastsim: {w_em}.{em_key}", "electrical minus mechanical power")
    # transmission
    o.section(1, "gearbox", f"fastsim: {w_tx}")
    o.value(2, "type", "gearbox", f"fastsim: {w_tx}")
    o.value(
        2,
        "ratios",
        [1.0],
        "assumed, because FASTSim has no ratio: with speed-independent losses and no speed limits the ratio changes nothing",
    )
    o.value(2, "efficiency", eta_tx, f"fastsim: {w_tx}.eff_interp (both directions)")
    o.value(2, "source", f"FASTSim {w_tx} of {file_name[:100]}", f"fastsim: {w_tx}")
    # battery
    cap_ah = energy / (u * 3600.0)
    o.section(1, "battery", f"fastsim: {w_res}")
    o.value(2, "type", "battery", f"fastsim: {w_res} (reversible energy storage)")
    o.value(
        2,
        "source",
        f"FASTSim {w_res} of {file_name[:100]}: one equivalent cell",
        f"fastsim: {w_res}",
    )
    o.comment(
        "FASTSim's battery has energy, power and a constant efficiency, no voltage, no cells:\n"
        "one equivalent cell of constant open-circuit voltage holds the pack's energy; its\n"
        "resistance follows FASTSim's efficiency over terminal powers up to\n"
        f"{p_batt / 1e3:.1f} kW (the motor's and the auxiliaries'; fractions of that below).\n"
        f"fit: {res_fit.errors()}",
        2,
    )
    o.value(
        2,
        "cells_series",
        1,
        "assumed, because FASTSim has no cells: one equivalent cell for the pack",
    )
    o.section(2, "cell", "assumed, because FASTSim has no cell model (above)")
    o.value(
        3,
        "kind",
        "affine",
        "assumed, because FASTSim has no cell model: constant OCV (no capacitance)",
    )
    o.value(
        3,
        "u0_v",
        u,
        "assumed, because FASTSim has no voltage: it scales the currents only, not energy or losses",
    )
    o.value(
        3,
        "capacity_ah",
        float(f"{cap_ah:.10g}"),
        f"fastsim: {w_res}.energy_capacity_joules / (3600 x u0_v) ({energy / 3.6e6:.4g} kWh)",
    )
    o.value(
        3,
        "resistance_ohm",
        float(f"{r_pack:.6g}"),
        f"fastsim: {w_res}.eff_interp = {eta_res:.6g} one way, fitted as R P^2 / u0_v^2",
    )
    o.value(2, "soc_min", soc_lo, f"fastsim: {w_res}.min_soc")
    o.value(2, "soc_max", soc_hi, f"fastsim: {w_res}.max_soc")
    soc0, why0 = _initial_soc(res, w_res, soc_lo, soc_hi)
    o.value(2, "soc_initial", soc0, why0)
    p_dis_ceiling = u * u / (4.0 * r_pack)
    if p_res < p_dis_ceiling:
        i_dis = (u - math.sqrt(u * u - 4.0 * r_pack * p_res)) / (2.0 * r_pack)
        o.value(
            2,
            "max_discharge_current_a",
            float(f"{i_dis:.6g}"),
            f"fastsim: {w_res}.pwr_out_max_watts (the current giving it at the terminals)",
        )
    else:
        o.comment(
            f"fastsim: {w_res}.pwr_out_max_watts = {p_res / 1e3:g} kW is above what the equivalent "
            f"cell can give ({p_dis_ceiling / 1e3:.0f} kW): no discharge current limit",
            2,
        )
    i_ch = (-u + math.sqrt(u * u + 4.0 * r_pack * p_res)) / (2.0 * r_pack)
    o.value(
        2,
        "max_charge_current_a",
        float(f"{i_ch:.6g}"),
        f"fastsim: {w_res}.pwr_out_max_watts (the current taking it at the terminals)",
    )

    o.section(0, "prices", f"fastsim: {where}.fs, and assumptions")
    if lhv_j is not None:
        lhv = src.num(fs, f"{where}.fs", "specific_energy_joules_per_kilogram") / 1e6
        lhv_why = f"fastsim: {where}.fs.specific_energy_joules_per_kilogram / 1e6"
    else:
        lhv = GASOLINE_LHV_MJ_PER_KG
        lhv_why = (
            f"assumed, because {where}.fs.specific_energy_joules_per_kilogram is empty: gasoline, "
            "as FASTSim's own 2012_Ford_Fusion.yaml"
        )
    o.value(1, "fuel_lhv_mj_per_kg", lhv, lhv_why)
    o.value(
        1,
        "fuel_density_kg_per_l",
        float(f"{GGE_MJ_PER_L / lhv:.6g}"),
        "assumed, because FASTSim has no density: LHV x density = 33.7 kWh per US gallon, the gasoline gallon equivalent FASTSim reports by",
    )
    o.value(
        1,
        "fuel_eur_per_l",
        1.6,
        "assumed, because FASTSim has no price (hevstudy's default); charge-sustaining, the cost is proportional to the fuel",
    )

    o.section(0, "cycle", "assumed, because a FASTSim vehicle file names no cycle")
    o.value(
        1,
        "name",
        cycle,
        "assumed, because a FASTSim vehicle file names no cycle (hevstudy import --cycle)",
    )

    o.section(0, "solver", "assumed, because the DP's settings are no FASTSim field")
    o.value(
        1,
        "soc_points",
        DP_SOC_POINTS,
        "assumed, because the DP's grid is no FASTSim field: 3.5x finer than the default; fuel within 0.01 % of 2401 points (docs/import.md)",
    )
    o.value(
        1,
        "control_points",
        DP_CONTROL_POINTS,
        "assumed, because the DP's grid is no FASTSim field: 2x the default; fuel within 0.01 % of 401 points (docs/import.md)",
    )
    return {"engine": fe_fit, "motor": em_fit, "battery": res_fit}


def _loss(o: _Out, fit: Fit, source: str, what: str) -> None:
    o.section(2, "loss", f"{source}: {what}, c0 + c1 P + c2 P^2, P the shaft power")
    o.comment(f"fit: {fit.errors()}", 3)
    o.value(
        3,
        "kind",
        "quadratic",
        "assumed, because FASTSim's efficiency depends on power only (header)",
    )
    o.value(
        3,
        "speed_rpm",
        [0.0],
        "assumed, because FASTSim's efficiency has no speed: one point = any speed",
    )
    o.value(3, "c0_kw", [float(f"{fit.c0_w / 1e3:.6g}")], f"{source}, fitted")
    o.value(3, "c1", [float(f"{fit.c1:.6g}")], f"{source}, fitted")
    o.value(3, "c2_per_kw", [float(f"{fit.c2_per_w * 1e3:.6g}")], f"{source}, fitted")


def _aux_control(pt: Any) -> str:
    a = pt.get("aux_cntrl") if isinstance(pt, dict) else None
    return str(a)[:40] if isinstance(a, str) else "not given"


def _initial_soc(res: Any, w_res: str, lo: float, hi: float) -> tuple[float, str]:
    state = res.get("state") if isinstance(res, dict) else None
    soc = state.get("soc") if isinstance(state, dict) else None
    if isinstance(soc, (int, float)) and not isinstance(soc, bool) and lo <= soc <= hi:
        return float(soc), (
            f"fastsim: {w_res}.state.soc (charge-sustaining as FASTSim's balance_soc: the DP ends at or above it)"
        )
    mid = round(0.5 * (lo + hi), 6)
    return mid, (
        f"assumed, because {w_res}.state.soc is not in the SOC window: its middle "
        "(charge-sustaining: the DP ends at or above it)"
    )
