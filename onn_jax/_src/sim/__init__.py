"""Robots in MuJoCo (internal; the public names are in :mod:`onn_jax.sim`).

Importing this package picks MuJoCo's offscreen GL backend unless ``MUJOCO_GL`` is
already set: EGL where its library is found, else OSMesa where that is, else none
(simulation works; rendering then raises a clear error). MuJoCo reads the variable once,
when it is first imported, so import this package before ``mujoco``.
"""

import ctypes.util
import os

if "MUJOCO_GL" not in os.environ:
    # Naming a backend whose library is missing makes `import mujoco` itself fail.
    if ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"
    elif ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "osmesa"

import contextlib
import io

# mujoco.mjx prints "Failed to import warp" on stdout when its optional Warp
# implementation is absent, and Warp, where it is installed, greets on stdout when it
# first initialises: neither line is news to a user of this package.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
try:
    import warp
except ImportError:
    pass
else:
    warp.config.log_level = warp.LOG_WARNING
