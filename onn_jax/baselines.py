"""The paper's peers: CDS-ODS, the PCPG and the periodic look-up table.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.baselines.cds_ods import (
    CDSODSConfig,
    cds_ods_init,
    cds_ods_learn,
)
from onn_jax._src.baselines.online import (
    PeriodicTable,
    periodic_table,
    teach,
)
from onn_jax._src.baselines.pcpg import (
    PCPGConfig,
    pcpg_init,
    pcpg_learn,
)

__all__ = [
    "CDSODSConfig",
    "PCPGConfig",
    "PeriodicTable",
    "cds_ods_init",
    "cds_ods_learn",
    "pcpg_init",
    "pcpg_learn",
    "periodic_table",
    "teach",
]
