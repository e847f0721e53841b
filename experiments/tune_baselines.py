"""Tune the baselines' learning rates on a suite the comparison does not use.

PCPG's ``eps, eta`` and CDS-ODS's ``K`` on a small grid, each on 16 patterns (the six
joints of one walking setting that the comparison's suite lacks, and 10 random
signals of pattern seed 1; the comparison uses seed 0), 2 initialisations each,
300 periods. Writes ``experiments/tune_baselines.json``; the best settings are the
defaults of :class:`onn_jax.experiments.compare.CompareConfig`.

    python experiments/tune_baselines.py
"""

from __future__ import annotations

import dataclasses
import json
import os

import jax

from onn_jax.baselines import CDSODSConfig, PCPGConfig
from onn_jax.experiments import CompareConfig, compare, summary
from onn_jax.gaits import pattern_suite

CRITERIA = (
    "convergence_rate",
    "convergence_time",
    "training_error",
    "testing_error",
    "testing_error_rel",
)


def main() -> None:
    patterns = pattern_suite(1, walking_settings=((0.03, 0.55),), num_random=10)
    grid = [
        ("pcpg", {"pcpg": PCPGConfig(eps=e, eta=h)})
        for e in (0.9, 3.0, 6.0)
        for h in (0.5, 2.0)
    ] + [("cds_ods", {"cds_ods": CDSODSConfig(coupling=k)}) for k in (2.0, 5.0, 20.0)]
    rows = []
    for method, settings in grid:
        cfg = CompareConfig(seeds=2, online_epochs=300, methods=(method,), **settings)
        row = summary(compare(jax.random.key(1), patterns, cfg))[method]
        rows.append(
            {
                "method": method,
                "settings": {k: dataclasses.asdict(v) for k, v in settings.items()},
                **{k: row[k]["mean"] for k in CRITERIA},
            }
        )
        print(rows[-1], flush=True)
    path = os.path.join(os.path.dirname(__file__), "tune_baselines.json")
    with open(path, "w") as f:
        json.dump({"patterns": len(patterns), "seeds": 2, "rows": rows}, f, indent=2)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
