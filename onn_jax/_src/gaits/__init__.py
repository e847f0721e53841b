"""Reference walking trajectories (internal): the public names are in
:mod:`onn_jax.gaits`."""
