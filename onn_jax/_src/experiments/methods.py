"""The methods of Table II by name, in the table's order (no JAX here: the command
line lists them in its help)."""

METHODS = (
    "onn_ngpso",
    "onn_pso",
    "onn_ng",
    "onn_ngpso_lsq",
    "onn_ngpso_auto",
    "evosax_pso",
    "pcpg",
    "cds_ods",
)
