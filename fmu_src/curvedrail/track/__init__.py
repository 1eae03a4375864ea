"""The rail on its supports as a structure: the curved Timoshenko beam's field matrices (out of
plane :mod:`.field`, both planes :mod:`.field3d`, the lateral data :mod:`.lateral`), the infinite
periodic track (Floquet: :mod:`.periodic`, :mod:`.periodic3d`), finite beams (:mod:`.finite`,
:mod:`.finite3d`) and moving loads on them (:mod:`.moving`, :mod:`.moving_finite`)."""
from .._copies import with_copies

__path__ = with_copies(__path__, __name__)   # every FMU's copy (curvedrail._copies)
