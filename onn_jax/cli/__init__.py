"""The ``onn-jax`` command line: ``train``, ``sweep``, ``compare``, ``gait``,
``simulate`` and ``rollout``; ``onn-jax COMMAND --help`` lists each one's options.

Public API: :func:`main` (run one command from a list of arguments, returning its exit
status) and :func:`run` (the console script).
"""

from onn_jax._src.cli import main, run

__all__ = ["main", "run"]
