"""`curvedrail build-fmus`: the rail FMU and the vehicle FMU of a case, built side by side."""
from __future__ import annotations

from pathlib import Path

from . import build, cases, ssp


def build_fmus(case_name, out_dir: Path, ship_greens: bool = True) -> dict[str, Path]:
    """Build DIR/CurvedRailTrack.fmu (and DIR/MetroTrain.fmu) for the case; returns their paths."""
    from curvedrail.vehicle import VehicleModel

    case = cases.load_case(case_name) if not isinstance(case_name, dict) else case_name
    model = VehicleModel(cases.train_from(case))
    s0 = model.wheel_positions(cases.front_position(case))
    params = build.rail_parameters_from_case(case, s0)
    out = {"rail": build.build_rail_fmu(params, len(s0), out_dir, static_forces=model.static_wheel_loads(),
                                        ship_greens=ship_greens, substeps=build.substeps_of(case))}
    if hasattr(build, "build_vehicle_fmu"):
        out["vehicle"] = build.build_vehicle_fmu(case, out_dir)
    ssp.write_ssp(out, Path(out_dir) / ssp.ARCHIVE, case)   # DIR/CurvedRailCosim.ssp (both FMUs, wiring, parameters)
    return out
