"""The FMI layer: the thin layer over fmpy (:mod:`.slave`: variables by name, vectorised get/set,
captured log), an FMU in its own worker process (:mod:`.remote`), the cache of built FMUs
(:mod:`.fmu_cache`). It knows no case file (the FMUs of a case are :mod:`railcosim.fmus`). The
slave's names below are the package's public API."""
from .slave import FMUError, Slave, union_of

__all__ = ["FMUError", "Slave", "union_of"]
