"""Moving Green's functions of the periodic track and the convolution engines of the rail FMU.

:mod:`.tables` (the lattice and the kernels' table), :mod:`.shear` (the free rail's shear waves above
the receptance's range), :mod:`.tailfit` (the kernels' tails as damped exponentials), :mod:`.engines`
(the convolutions and the gathered outputs), :mod:`.cache` (tables on disk), :mod:`.observer` (the
fixed observation point). The names below are the package's public API."""
from .._copies import with_copies

__path__ = with_copies(__path__, __name__)   # every FMU's copy (curvedrail._copies)
from .tables import (GreensTable, SUPPORT_WINDOW_S, WHEEL_F_MAX_HZ, compute_greens, default_f_max, lattice)
from .shear import (BLEND_FROM, BLEND_TO, SHEAR_F_MAX_HZ, SHEAR_LAGS, SHEAR_LAG_DF_HZ, SHEAR_LAG_F_HZ,
                    SHEAR_POINTS, shear_tail_applies)
from .tailfit import (TAIL_FIT, TAIL_POLES_TWO_PLANES, class_kinds, exp_tail_tables, exp_tail_tables_cached,
                      tail_cache_path, tail_file)
from .engines import (Convolution, ExpTailConvolution, ForceHistory, GatherOutput)
from .cache import (CACHE_VERSION, cache_dir, greens_table, load_table, save_table, table_key)
from .observer import (LATERAL_KINK_VERSION, LATERAL_OBS_PER_BAY, OBSERVATION_VERSION, ObservationTable,
                       Observer, compute_observation, kink_weights, lateral_kink_applies, lateral_shear_rail,
                       observation_key, observation_table, spread_abs)
__all__ = ["GreensTable", "SUPPORT_WINDOW_S", "WHEEL_F_MAX_HZ", "compute_greens", "default_f_max", "lattice",
           "BLEND_FROM", "BLEND_TO", "SHEAR_F_MAX_HZ", "SHEAR_LAGS", "SHEAR_LAG_DF_HZ", "SHEAR_LAG_F_HZ",
           "SHEAR_POINTS", "shear_tail_applies", "TAIL_FIT", "TAIL_POLES_TWO_PLANES", "class_kinds",
           "exp_tail_tables", "exp_tail_tables_cached", "tail_cache_path", "tail_file", "Convolution",
           "ExpTailConvolution", "ForceHistory", "GatherOutput", "CACHE_VERSION", "cache_dir", "greens_table",
           "load_table", "save_table", "table_key", "LATERAL_KINK_VERSION", "LATERAL_OBS_PER_BAY",
           "OBSERVATION_VERSION", "ObservationTable", "Observer", "compute_observation", "kink_weights",
           "lateral_kink_applies", "lateral_shear_rail", "observation_key", "observation_table", "spread_abs"]
