"""``python -m onn_jax.cli``: the ``onn-jax`` command."""

from onn_jax.cli import run

run()
