"""The vertical half-vehicle model on one rail (:mod:`.cars`, :mod:`.integrators`), the car on both
rails (:mod:`.two_sided`), the wheel-rail contact (:mod:`.contact`), roughness (:mod:`.roughness`) and
the quasi-static curving forces (:mod:`.curving`). The names below (the one-rail model) are the
package's public API; the other modules are imported by name."""
from .._copies import with_copies

__path__ = with_copies(__path__, __name__)   # every FMU's copy (curvedrail._copies)
from .cars import (CAR_DOFS, CarParams, GRAVITY, NDOF_CAR, TrainParams, VehicleModel, metro_car, metro_train,
                   payload_for_axle_load, static_equilibrium)
from .integrators import (ContactIntegrator, ForceDrivenIntegrator, VehicleIntegrator)
__all__ = ["CAR_DOFS", "CarParams", "GRAVITY", "NDOF_CAR", "TrainParams", "VehicleModel", "metro_car",
           "metro_train", "payload_for_axle_load", "static_equilibrium", "ContactIntegrator",
           "ForceDrivenIntegrator", "VehicleIntegrator"]
