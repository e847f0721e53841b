"""Training's internals: the search box and arrays of a run (``problem``), one NG-PSO
iteration (``step``), the stage loop (``loop``), the drivers :func:`driver.train` and
:func:`driver.sweep`, checkpoints and sharding. Importing the package imports none of
them (``config`` is read by the command line's ``--help``, without JAX)."""
