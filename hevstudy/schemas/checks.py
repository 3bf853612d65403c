"""Cross-field checks of a validated Study (PyPSA's consistency checks): run before any model.

Each raises ConfigError naming the field path; pydantic has already checked single fields.
"""

from __future__ import annotations

from pathlib import Path

from hevstudy.errors import ConfigError
from hevstudy.schemas.solver_options import (
    BOTH_METHODS,
    MODEL_FORMULATIONS,
    check_options,
    default_formulation,
    uses_convex,
    uses_dp,
)
from hevstudy.schemas.study import CycleSpec, Study
from hevstudy.schemas.wear import check_wear

#: component types each topology needs (at least one of each group)
REQUIRED: dict[str, list[tuple[str, ...]]] = {
    "series": [("egu",), ("electric_machine",), ("battery", "supercapacitor")],
    "parallel": [("engine",), ("electric_machine",), ("battery",)],
    "electric": [("electric_machine",), ("battery", "supercapacitor")],
    "conventional": [("engine",), ("gearbox", "final_drive")],
    "power_split": [
        ("engine",),
        ("electric_machine",),
        ("battery",),
        ("final_drive",),
        ("planetary",),
    ],
}

#: the methods that solve a power-split car so far: the DP over engine speed and torque
#: (``dp/formulations/power_split.py``), ECMS on its columns (``ecms/power_split.py``), the
#: convex program's relaxation (``convex/power_split.py``), the DP's check of its design and the
#: alternation of the two
POWER_SPLIT_METHODS = ("dp", "ecms", "convex", "convex+dp", "alternate")

#: component types a power-split car (THS) has none of: its planetary is its transmission
POWER_SPLIT_REFUSED = ("egu", "gearbox", "cvt", "supercapacitor", "charger")

#: the methods that solve a conventional car: the convex program (the engine's size, the fuel
#: on the gear rule's schedule) and the DP (the gears' optimum), and the DP's check of the
#: convex design; ECMS and alternate trade electric against fuel energy, which it has not
CONVENTIONAL_METHODS = ("convex", "dp", "convex+dp")

#: component types a conventional car has none of (it is the hybrid without them)
CONVENTIONAL_REFUSED = ("electric_machine", "battery", "supercapacitor", "egu", "charger", "cvt")

#: the methods that solve a battery-electric car: with one energy source on board the energy
#: management has no freedom left (brakes aside), so there is nothing for a DP or a controller
#: to decide; the convex program sizes the car (battery, motor, charger) for cost and range
ELECTRIC_METHODS = ("convex",)


#: the topologies each method solves where it does not solve them all (``check_method_topology``)
METHOD_TOPOLOGIES: dict[str, tuple[str, ...]] = {"ecms": ("series", "parallel", "power_split")}


def check_study(study: Study, *, file: str | None = None, base_dir: Path | None = None) -> None:
    """All cross-field checks; the first failure raises ConfigError."""
    check_topology(study, file)
    check_method_topology(study, file)
    check_cycle_count(study, file)
    check_charging(study, file)
    check_cycle(study, file, base_dir)
    check_solver(study, file)
    check_wear(study, study_methods(study), file)  # convex, one cycle (schemas/wear.py)
    check_catalyst(study, file)


def check_topology(study: Study, file: str | None) -> None:
    types = {c.type for c in study.components.values()}
    for group in REQUIRED[study.topology]:
        if not types.intersection(group):
            raise ConfigError(
                f"a {study.topology} powertrain needs a component of type {' or '.join(group)}",
                file=file,
                path="components",
                hint=f"add e.g. components.{group[0]}: {{type: {group[0]}, ...}}",
            )
    if study.topology == "series" and "engine" in types:
        raise ConfigError(
            "a series powertrain has an engine-generator unit (type egu), not a bare engine",
            file=file,
            path="components",
        )
    if study.topology == "parallel" and "egu" in types:
        raise ConfigError(
            "a parallel powertrain has no engine-generator unit", file=file, path="components"
        )
    if study.topology == "electric":
        check_electric(study, types, file)
    if study.topology == "conventional":
        check_conventional(study, file)
    if study.topology == "power_split":
        check_power_split(study, file)
    elif "planetary" in types:
        name = next(n for n, c in study.components.items() if c.type == "planetary")
        raise ConfigError(
            f"a planetary gear set (components.{name}) belongs to topology power_split only",
            file=file,
            path=f"components.{name}",
            hint="remove it, or use topology: power_split",
        )
    elif study.solver.formulation == "power_split":
        raise ConfigError(
            f"the power_split formulation needs topology: power_split, the study has "
            f"{study.topology}",
            file=file,
            path="solver.formulation",
        )
    for name, comp in study.components.items():
        if (
            comp.type in ("engine", "electric_machine")
            and comp.limits is not None
            and comp.max_speed_rpm is not None
            and comp.limits.speed_rpm[0] > comp.max_speed_rpm
        ):
            raise ConfigError(
                "limits.speed_rpm starts above max_speed_rpm",
                file=file,
                path=f"components.{name}.limits.speed_rpm",
            )


def check_electric(study: Study, types: set, file: str | None) -> None:
    """A battery-electric study: no engine of any kind, one traction motor, method convex, an
    objective that is not fuel alone."""
    for t in ("egu", "engine"):
        if t in types:
            name = next(n for n, c in study.components.items() if c.type == t)
            raise ConfigError(
                f"a battery-electric powertrain has no engine (components.{name} is of type {t})",
                file=file,
                path=f"components.{name}",
                hint="remove it, or use topology: series (a range extender) or parallel",
            )
    for m in study_methods(study):
        if m not in ELECTRIC_METHODS:
            raise ConfigError(
                f"method {m} does not solve topology electric: a battery-electric car has one "
                "energy source, so its energy management has nothing for a DP or a controller "
                "to decide; the convex program sizes it",
                file=file,
                path="method",
                hint="use method: convex",
            )
    o = study.objective
    w_cost, w_co2 = (
        {"cost": (1, 0), "fuel": (0, 0), "co2": (0, 1)}.get(o, (0, 0))
        if isinstance(o, str)
        else (o.cost_per_eur, o.co2_per_kg)
    )
    ttw = study.emissions.basis == "ttw"
    if w_cost == 0 and (w_co2 == 0 or ttw):
        what = "fuel" if w_co2 == 0 else "tank-to-wheel CO2"
        raise ConfigError(
            f"the objective ({what} alone) on a battery-electric car minimises nothing: it "
            "burns no fuel",
            file=file,
            path="objective",
            hint="use cost, or co2 on emissions.basis: wtw (the grid's CO2)",
        )


def check_method_topology(study: Study, file: str | None) -> None:
    """A method that cannot solve the study's topology is refused, naming both: ``ecms``
    solves series and parallel powertrains, the parallel one with a stepped gearbox only (its
    controller chooses among the gears; docs/ecms.md), on the method-neutral model (not a
    formulation with its own model)."""
    for m in study_methods(study):
        ok = METHOD_TOPOLOGIES.get(m)
        if ok is not None and study.topology not in ok:
            raise ConfigError(
                f"method {m} does not solve the {study.topology} topology (it solves "
                f"{', '.join(ok)})",
                file=file,
                path="topology",
            )
        if m != "ecms":
            continue
        cvt = study.of_type("cvt")
        if study.topology == "parallel" and cvt:
            raise ConfigError(
                "method ecms does not solve the parallel topology with a CVT (type: cvt): its "
                "controller chooses among a stepped gearbox's gears",
                file=file,
                path=f"components.{next(iter(cvt))}",
                hint="use method: convex for a CVT, or a gearbox (type: gearbox)",
            )
        form = study.solver.formulation
        if form is not None and form not in MODEL_FORMULATIONS:
            raise ConfigError(
                f"method ecms runs on the method-neutral model of the {study.topology} "
                f"topology; the {form} formulation has its own model",
                file=file,
                path="solver.formulation",
                hint=f"omit solver.formulation (the {study.topology} formulation)",
            )


def check_conventional(study: Study, file: str | None) -> None:
    """A conventional study: engine and stepped gearbox, nothing electric, no charging, and
    a method that solves it (``CONVENTIONAL_METHODS``)."""
    for name, comp in study.components.items():
        if comp.type in CONVENTIONAL_REFUSED:
            raise ConfigError(
                f"a conventional powertrain has no {comp.type} (components.{name}): it is the "
                "engine and the gearbox alone",
                file=file,
                path=f"components.{name}",
                hint="remove it, or use topology: parallel (a hybrid)",
            )
    if study.charging.mode != "none":
        raise ConfigError(
            "a conventional car has nothing to charge", file=file, path="charging.mode"
        )
    for m in study_methods(study):
        if m not in CONVENTIONAL_METHODS:
            raise ConfigError(
                f"method {m} does not solve topology conventional: with no motor and no "
                "battery there is no electric energy to trade against fuel; the DP chooses "
                "its gears and the convex program sizes its engine",
                file=file,
                path="method",
                hint="use method: " + ", ".join(CONVENTIONAL_METHODS),
            )


def check_power_split(study: Study, file: str | None) -> None:
    """A power-split study: one engine, one planetary, one battery, one final drive, two
    electric machines with roles mg1 and mg2 (one each), no gearbox, no charging, and a
    method that solves it (``POWER_SPLIT_METHODS``)."""
    for name, comp in study.components.items():
        if comp.type in POWER_SPLIT_REFUSED:
            raise ConfigError(
                f"a power-split powertrain has no {comp.type} (components.{name}): the "
                "planetary gear set is its transmission, one battery its store",
                file=file,
                path=f"components.{name}",
                hint="remove it",
            )
    for kind in ("engine", "planetary", "battery", "final_drive"):
        found = study.of_type(kind)
        if len(found) > 1:
            raise ConfigError(
                f"a power-split powertrain has one {kind}, the study has {len(found)} "
                f"({', '.join(found)})",
                file=file,
                path=f"components.{list(found)[1]}",
            )
    machines = study.of_type("electric_machine")
    for role in ("mg1", "mg2"):
        named = [n for n, c in machines.items() if c.role == role]
        if len(named) != 1:
            raise ConfigError(
                f"a power-split powertrain needs exactly one electric machine with role: {role} "
                f"({'MG1 on the sun' if role == 'mg1' else 'MG2 on the ring'}); the study has "
                f"{len(named)}" + (f" ({', '.join(named)})" if named else ""),
                file=file,
                path="components",
                hint=f"set role: {role} on one electric_machine",
            )
    extra = [n for n, c in machines.items() if c.role is None]
    if extra:
        raise ConfigError(
            "every electric machine of a power-split powertrain has a role (mg1 or mg2)",
            file=file,
            path=f"components.{extra[0]}.role",
        )
    form = study.solver.formulation
    if form is not None and form != "power_split":
        raise ConfigError(
            f"a power_split study is solved by the power_split formulation, not {form}",
            file=file,
            path="solver.formulation",
            hint="omit solver.formulation",
        )
    if study.charging.mode != "none":
        raise ConfigError(
            "the power-split model has no charger yet (a charge-sustaining hybrid)",
            file=file,
            path="charging.mode",
        )
    for m in study_methods(study):
        if m not in POWER_SPLIT_METHODS:
            raise ConfigError(
                f"method {m} does not solve topology power_split: the DP over engine "
                "speed and torque (dp/formulations/power_split.py), ECMS on its columns and "
                "the convex program (convex/power_split.py) do",
                file=file,
                path="method",
                hint="use method: " + ", ".join(POWER_SPLIT_METHODS),
            )


def check_charging(study: Study, file: str | None) -> None:
    ch = study.charging
    if ch.mode == "none":
        return
    comp = study.components.get(ch.charger)
    if comp is None or comp.type != "charger":
        raise ConfigError(
            f"charging mode {ch.mode!r} names charger {ch.charger!r}, but there is no component of "
            "type charger by that name",
            file=file,
            path="charging.charger",
        )
    for _at, spec in cycle_specs(study):
        bus = spec.bus_line
        if ch.mode == "stops" and bus is not None:
            n = len(bus.stop_positions_m)
            bad = [s for s in ch.stops if s >= n]
            if bad:
                raise ConfigError(
                    f"charger at stop {bad[0]}, but the route has stops 0..{n - 1} only",
                    file=file,
                    path="charging.stops",
                )
            dwell = bus.dwell_s if isinstance(bus.dwell_s, list) else [bus.dwell_s] * n
            short = [s for s in ch.stops if dwell[s] < ch.duration_s]
            if short:
                raise ConfigError(
                    f"charging lasts {ch.duration_s} s but the bus dwells only {dwell[short[0]]} s "
                    f"at stop {short[0]}",
                    file=file,
                    path="charging.duration_s",
                )


def check_cycle_count(study: Study, file: str | None) -> None:
    """Exactly one of ``cycle`` and ``cycles``."""
    if (study.cycle is None) == (study.cycles is None):
        raise ConfigError(
            "give exactly one of cycle (one cycle) and cycles (several, weighted)"
            + (" (got both)" if study.cycle is not None else ""),
            file=file,
            path="cycles" if study.cycles is not None else "cycle",
        )


def cycle_specs(study: Study) -> list[tuple[str, CycleSpec]]:
    """(field path, spec) of each cycle the study names: ``cycle``, or ``cycles[i]``."""
    if study.cycles is not None:
        return [(f"cycles[{i}]", c) for i, c in enumerate(study.cycles)]
    return [] if study.cycle is None else [("cycle", study.cycle)]


def check_cycle(study: Study, file: str | None, base_dir: Path | None) -> None:
    for at, spec in cycle_specs(study):
        _check_cycle_file(spec, at, file, base_dir)


def _check_cycle_file(spec: CycleSpec, at: str, file: str | None, base_dir: Path | None) -> None:
    if spec.file is not None and base_dir is not None:
        p = Path(spec.file)
        if not p.is_absolute():
            p = base_dir / p
        if not p.exists():
            raise ConfigError(
                f"cycle file {spec.file!r} not found (looked at {p})", file=file, path=f"{at}.file"
            )
        if not p.is_file():
            raise ConfigError(
                f"cycle file {spec.file!r} is not a regular file (a folder, device or pipe)",
                file=file,
                path=f"{at}.file",
            )


def check_catalyst(study: Study, file: str | None) -> None:
    """``emissions.catalyst`` is the second state of one DP formulation, the one-buffer series
    DP (``dp/formulations/catalyst.py``: the EGU's operating point is its power); any other
    method, topology or formulation would ignore it, so it is refused naming both."""
    if study.emissions.catalyst is None:
        return
    path = "emissions.catalyst"
    for m in study_methods(study):
        if m != "dp":
            raise ConfigError(
                f"method {m} does not take a catalyst model on the {study.topology} topology: "
                "the cold-start catalyst is a state of the series DP only (method dp)",
                file=file,
                path=path,
                hint="use method: dp on a series study, or drop emissions.catalyst",
            )
    form = study.solver.formulation or default_formulation(study.topology)
    if study.topology != "series" or form != "series":
        raise ConfigError(
            f"method dp does not take a catalyst model on the {study.topology} topology"
            + (f" (formulation {form})" if form != study.topology else "")
            + ": the cold-start catalyst DP is the series formulation's (the EGU's operating "
            "point is its power)",
            file=file,
            path=path,
            hint="use a series study with formulation series, or drop emissions.catalyst",
        )
    buffers = study.of_type("battery", "supercapacitor")
    if len(buffers) != 1:
        raise ConfigError(
            f"the catalyst DP takes one buffer (its states are the SOC and the catalyst "
            f"temperature); the study has {len(buffers)}",
            file=file,
            path=path,
        )
    for name, c in buffers.items():
        if getattr(c, "thermal", None) is not None:
            raise ConfigError(
                "the catalyst DP has the catalyst temperature as its second state, not the "
                "pack's: a thermal battery and a catalyst together are not solved",
                file=file,
                path=f"components.{name}.thermal",
            )
    if study.cycles is not None:
        raise ConfigError(
            "the catalyst DP takes one cycle (a cold start); the study gives several",
            file=file,
            path="cycles",
        )


def study_methods(study: Study) -> list[str]:
    """The methods the study's jobs use: its own and every method its sweeps list."""
    sweeps = study.sweep if isinstance(study.sweep, list) else [study.sweep]
    methods = [m for sw in sweeps for m in sw.methods] or [study.method]
    return list(dict.fromkeys(methods))


def option_kinds(study: Study) -> list[str]:
    """What reads ``solver.options`` in this study's jobs: ``convex`` and/or the DP formulation."""
    form = study.solver.formulation or default_formulation(study.topology)
    if form == "series" and len(study.of_type("battery", "supercapacitor")) == 2:
        form = "series_buffers"  # the two-state DP (dp/formulations/buffers.py)
    kinds = []
    for m in study_methods(study):
        kinds += (["convex"] if uses_convex(m) else []) + ([form] if uses_dp(m) else [])
        kinds += ["alternate"] if m == "alternate" else []
    return list(dict.fromkeys(kinds))


#: the ``solver.options`` of the series DP's baselines and endurance run (docs/dp.md)
SERIES_EXTRA_OPTIONS = (
    "rule_kind",
    "rule",
    "other_rules",
    "laps",
    "target_laps",
    "endurance_soc_start",
    "endurance_soc_floor",
)


def check_series_extras(study: Study, form: str, file: str | None) -> None:
    """ConfigError naming ``solver.rule_based`` or the option when a study asks for a
    rule-based baseline or an endurance run that nothing would run: only the one-buffer
    series DP on a car without a charger has them (``dp.formulations.series``); elsewhere they
    were ignored silently. (The baseline's settings without ``solver.rule_based`` stay valid:
    ``--set solver.rule_based=false`` turns the baseline off.)"""
    sol = study.solver
    given = [k for k in SERIES_EXTRA_OPTIONS if k in sol.options]
    if not sol.rule_based and not given:
        return
    path = "solver.rule_based" if sol.rule_based else f"solver.options.{given[0]}"
    what = "a rule-based baseline" if sol.rule_based else f"{given[0]} (baselines, endurance)"
    dp_methods = [m for m in study_methods(study) if m == "dp"]
    buffers = study.of_type("battery", "supercapacitor")
    why = None
    if not dp_methods:
        why = f"method {study.method} runs none (they run beside the DP of method: dp)"
    elif form != "series" or study.topology != "series":
        why = f"the {form} DP has none"
    elif len(buffers) != 1:
        why = "the two-buffer series DP has none"
    elif any(getattr(c, "thermal", None) is not None for c in buffers.values()):
        why = "the thermal series DP has none"
    elif study.emissions.catalyst is not None:
        why = "the catalyst DP has none"
    elif study.cycles is not None:
        why = "a study with several cycles (cycles:) has none yet"
    elif study.charging.mode != "none":
        why = (
            "a study with a charger (charging.mode) has neither yet: the baselines do not model it"
        )
    elif any(getattr(c, "always_on", False) for c in study.of_type("egu").values()):
        why = "the EGU runs always_on, a fixed schedule no baseline chooses"
    if why is not None:
        raise ConfigError(
            f"{what}: only the one-buffer series DP runs it; {why}",
            file=file,
            path=path,
            hint="drop it, or use method: dp on a series study with one buffer "
            '(docs/dp.md, "Energy balance, baselines and endurance")',
        )


def check_solver(study: Study, file: str | None) -> None:
    sol = study.solver
    check_options(sol.options, option_kinds(study), file=file)
    form = sol.formulation or default_formulation(study.topology)
    both = [m for m in study_methods(study) if m in BOTH_METHODS]
    # the power_split formulation is built from the method-neutral model too
    # (powertrain.planetary), which the convex program of a power split reads
    own_model = form == "power_split" and study.topology == "power_split"
    if both and form not in MODEL_FORMULATIONS and not own_model:
        raise ConfigError(
            f"method {both[0]} runs the DP on the convex model; the {form} formulation has its "
            "own model",
            file=file,
            path="solver.formulation",
            hint=f"omit solver.formulation (the {study.topology} formulation) or use method: convex",
        )
    if sol.formulation is not None and form in MODEL_FORMULATIONS and form != study.topology:
        raise ConfigError(
            f"the {form} formulation needs topology: {form}, the study has {study.topology}",
            file=file,
            path="solver.formulation",
        )
    check_series_extras(study, form, file)
    lo, hi = sol.final_soc_min, sol.final_soc_max
    if (lo is None) != (hi is None):
        raise ConfigError(
            "give both final_soc_min and final_soc_max, or neither", file=file, path="solver"
        )
    if lo is not None and hi is not None:
        if not (0 <= lo <= hi <= 1):
            raise ConfigError(
                f"final SOC window [{lo}, {hi}] must satisfy 0 <= min <= max <= 1",
                file=file,
                path="solver.final_soc_min",
            )
        for name, comp in study.of_type("battery").items():
            if lo < comp.soc_min or hi > comp.soc_max:
                raise ConfigError(
                    f"final SOC window [{lo}, {hi}] leaves the SOC window [{comp.soc_min}, "
                    f"{comp.soc_max}] of {name}",
                    file=file,
                    path="solver.final_soc_min",
                )
    if uses_convex(study.method) and sol.backend == "osqp":
        free = [
            n
            for n, c in study.components.items()
            if hasattr(c, "scale") and not isinstance(c.scale, (int, float))
        ]
        if free:
            raise ConfigError(
                f"OSQP solves only the QP sub-case (fixed sizes); {free[0]} has a free scale",
                file=file,
                path="solver.backend",
                hint="use backend: clarabel or ecos",
            )
