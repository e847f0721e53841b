"""The paper's Table II: every method on the same patterns, seeds and budget,
its criteria and files.

Public API: the names in ``__all__``. The code lives in
``onn_jax._src``, which may change between releases."""

from onn_jax._src.backend import (
    library_versions,
)
from onn_jax._src.experiments.compare import (
    METHODS,
    PAPER_TABLE,
    CompareConfig,
    Comparison,
    compare,
)
from onn_jax._src.experiments.table import (
    criteria,
    harmonic_reach,
    markdown_table,
    summary,
    write_outputs,
)

__all__ = [
    "METHODS",
    "PAPER_TABLE",
    "CompareConfig",
    "Comparison",
    "compare",
    "criteria",
    "harmonic_reach",
    "library_versions",
    "markdown_table",
    "summary",
    "write_outputs",
]
