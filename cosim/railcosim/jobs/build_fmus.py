"""`curvedrail build-fmus`: the rail FMU and the vehicle FMU of a case, built side by side.

Two coupling forms (``[coupling] form``, or ``forms`` here): 'force' writes CurvedRailTrack.fmu,
MetroTrain.fmu and CurvedRailCosim.ssp; 'contact' writes CurvedRailTrackContact.fmu,
MetroTrainContact.fmu and CurvedRailCosimContact.ssp (railcosim.jobs.contact_form).
"""
from __future__ import annotations

from pathlib import Path

from ..fmus import build

from .. import cases

from ..fmus import ssp


def build_fmus(case_name, out_dir: Path, ship_greens: bool = True, forms=None) -> dict[str, Path]:
    """Build the case's FMUs and SSP archives (``curvedrail build-fmus``).

    Parameters
    ----------
    case_name : str, path or dict
        A shipped case's name, a TOML file, or the parsed case.
    out_dir : path
        Where the FMUs and archives go.
    ship_greens : bool
        Compute (or take from the cache) the Green's function tables and ship them in the rail FMU.
    forms : sequence of {'force', 'contact'}, optional
        The coupling forms to build (default: the case's coupling.form).

    Returns
    -------
    dict of str to Path
        'rail', 'vehicle', 'ssp' (the force form); 'rail_contact', 'vehicle_contact',
        'ssp_contact' (the contact form); a two-rail case: 'rail_contact', 'vehicle_two_rails',
        'ssp_two_rails'.
    """
    from curvedrail.vehicle import VehicleModel

    case = cases.load_case(case_name) if not isinstance(case_name, dict) else case_name
    from . import two_rails
    if two_rails.rails_of(case) == 2:          # both rails: the contact form, the two-rail vehicle
        built = two_rails.build_two_rail_fmus(case, out_dir, ship_greens=ship_greens)
        return {"rail_contact": built["rail"], "vehicle_two_rails": built["vehicle"],
                "ssp_two_rails": two_rails.write_ssp(built, Path(out_dir) / two_rails.ARCHIVE, case)}
    forms = [build.form_of(case)] if forms is None else list(forms)
    out = {}
    if "force" in forms:
        model = VehicleModel(cases.train_from(case))
        s0 = model.wheel_positions(cases.front_position(case))
        params = build.rail_parameters_from_case(case, s0)
        P = model.static_wheel_loads()
        lateral = build.lateral_of(case)
        out["rail"] = build.build_rail_fmu(params, len(s0), out_dir, static_forces=P, ship_greens=ship_greens,
                                           substeps=build.substeps_of(case) if build.master_variables_of(case) else 0,
                                           lateral=lateral,
                                           static_lateral_forces=build.curving_forces(case, P)[0] if lateral else None)
        out["vehicle"] = build.build_vehicle_fmu(case, out_dir)
        out["ssp"] = ssp.write_ssp({"rail": out["rail"], "vehicle": out["vehicle"]}, Path(out_dir) / ssp.ARCHIVE, case)
    if "contact" in forms:
        if build.lateral_of(case):
            raise cases.ParameterError("[fmu] lateral = true is invalid with the contact form: the rail in both "
                                       "planes is built in the force form only")
        pair = build.build_contact_fmus(case, out_dir, ship_greens=ship_greens)
        out["rail_contact"], out["vehicle_contact"] = pair["rail"], pair["vehicle"]
        out["ssp_contact"] = ssp.write_ssp(pair, Path(out_dir) / ssp.ARCHIVE_CONTACT, case)
    return out
