"""``hevstudy cycles list|show``: the shipped drive cycles and their statistics."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hevstudy import cycles as cyc
from hevstudy.cli.output import JsonOption, cells, console, print_json, table
from hevstudy.errors import ConfigError
from hevstudy.powertrain.demand import wheel_demand
from hevstudy.schemas.load import read_yaml_mapping
from hevstudy.schemas.vehicle import Vehicle

app = typer.Typer(
    help="Drive cycles: list the shipped ones, show statistics.", no_args_is_help=True
)


@app.command("list")
def list_(as_json: JsonOption = False) -> None:
    """List the shipped drive cycles with duration, distance and speeds."""
    rows = [cyc.cycle_stats(cyc.load_cycle(name)) for name in cyc.list_cycles()]
    if as_json:
        print_json(rows)
        return
    t = table("name", "duration [s]", "distance [km]", "max [km/h]", "mean [km/h]", "stops")
    for r in rows:
        t.add_row(
            *cells(
                (
                    r["name"],
                    f"{r['duration_s']:.0f}",
                    f"{r['distance_km']:.2f}",
                    f"{r['max_speed_kmh']:.1f}",
                    f"{r['mean_speed_kmh']:.1f}",
                    r["stops"],
                )
            )
        )
    console.print(t)


def load_vehicle(path: Path) -> Vehicle:
    """A vehicle from a YAML file holding a vehicle mapping or a whole study (its ``vehicle``)."""
    from pydantic import ValidationError

    from hevstudy.schemas.load import describe_validation_error

    data = read_yaml_mapping(path)
    prefix = ""
    if "vehicle" in data:
        data, prefix = data["vehicle"], "vehicle"
        if not isinstance(data, dict):
            raise ConfigError("expected a mapping", file=str(path), path="vehicle")
    try:
        return Vehicle.model_validate(data)
    except ValidationError as exc:
        err = describe_validation_error(exc, data, str(path))
        if prefix and err.path:
            raise ConfigError(err.detail, file=str(path), path=f"{prefix}.{err.path}") from None
        raise err from None


def energy_stats(cycle: cyc.Cycle, vehicle: Vehicle) -> dict[str, float]:
    """Positive traction and braking energy at the wheels [kWh] and per distance [Wh/km]."""
    d = wheel_demand(cycle, vehicle)
    km = max(d.distance_m / 1000.0, 1e-12)
    trac = d.traction_energy_j / 3.6e6
    brake = d.braking_energy_j / 3.6e6
    return {
        "traction_energy_kwh": trac,
        "braking_energy_kwh": brake,
        "traction_energy_wh_per_km": trac * 1000 / km,
        "braking_energy_wh_per_km": brake * 1000 / km,
    }


@app.command("show")
def show(
    name_or_path: Annotated[str, typer.Argument(help="A shipped cycle name or a CSV file.")],
    vehicle: Annotated[
        Path | None, typer.Option("--vehicle", help="Vehicle or study YAML: adds wheel energies.")
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Statistics of one cycle; with --vehicle also the traction and braking energy at the wheels."""
    cycle = cyc.load_cycle(name_or_path)
    stats = dict(cyc.cycle_stats(cycle))
    if vehicle is not None:
        stats.update(energy_stats(cycle, load_vehicle(vehicle)))
    if as_json:
        print_json(stats)
        return
    units = {
        "duration_s": "s",
        "distance_km": "km",
        "max_speed_kmh": "km/h",
        "mean_speed_kmh": "km/h",
        "mean_moving_speed_kmh": "km/h",
        "traction_energy_kwh": "kWh",
        "braking_energy_kwh": "kWh",
        "traction_energy_wh_per_km": "Wh/km",
        "braking_energy_wh_per_km": "Wh/km",
    }
    t = table("quantity", "value", "unit", title=f"cycle {stats.get('name', name_or_path)}")
    for k, v in stats.items():
        if k == "name":
            continue
        t.add_row(*cells((k, f"{v:.4g}" if isinstance(v, float) else v, units.get(k, ""))))
    console.print(t)
