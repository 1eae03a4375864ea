"""What the FMUs step, over flat SI parameters with their checks: the rail under the moving train
(:mod:`.track_model`), the train (:mod:`.train_model`), the rail with the contact inside
(:mod:`.contact_track`), the train on both rails (:mod:`.two_rail_train`); and the monolithic
vehicle-track solver that is the co-simulation's reference (:mod:`.monolithic`)."""
from .._copies import with_copies

__path__ = with_copies(__path__, __name__)   # every FMU's copy (curvedrail._copies)
