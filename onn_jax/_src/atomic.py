"""Every file the library writes is written whole or not at all, and never through a
link: into a temporary file of its own beside the target, renamed onto it once
complete. A rename replaces a symbolic link at the target instead of following it, so
a link planted in an output folder cannot redirect a write; a reader never sees half a
file; a failed write (a full disk) leaves the earlier file as it was and raises.

And a file is read only once it is known to be what it should be: a regular file
(:func:`regular_head`), of the kind its first bytes say (:func:`file_kind`).

No JAX here: the command line imports it before JAX.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile


def check_target(path: str) -> None:
    """Raise ValueError unless ``path`` may be written as a file: not empty, not a
    directory, not a device, FIFO or socket (a link there is replaced, not
    followed)."""
    if not path:
        raise ValueError("the output path is empty; give a file name")
    if os.path.islink(path):
        return
    if os.path.isdir(path):
        raise ValueError(f"{path} is a directory; give a file name")
    if os.path.exists(path) and not stat.S_ISREG(os.stat(path).st_mode):
        raise ValueError(
            f"{path} is not a regular file (a device, FIFO or socket); give a file name"
        )


# The first bytes of formats a trajectory file is mistaken for.
_MAGIC = {
    b"\x1f\x8b": "gzip",
    b"PK": "a ZIP archive (an .npz?)",
    b"\x93NUMPY": "a single NumPy array (.npy)",
    b"BZh": "bzip2",
    b"\xfd7zXZ": "xz",
}


def file_kind(head: bytes) -> str | None:
    """What the first bytes ``head`` of a file say it is, or None for text."""
    for magic, kind in _MAGIC.items():
        if head.startswith(magic):
            return kind
    if head[:1] == b"\x80" and head[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
        return "a Python pickle"
    if b"\x00" in head:
        return "binary data"
    return None


def regular_head(path, error=ValueError) -> bytes:
    """The first 64 bytes of ``path``, once it is known to be a regular file (else
    ``error``): a FIFO would block the read and a device (``/dev/zero``) would never
    end."""
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise error(
            f"{path} is not a regular file (a FIFO, device or socket); give a file"
        )
    with open(path, "rb") as f:
        return f.read(64)


def not_npz(path, error=ValueError) -> str | None:
    """None where ``path`` (a regular file, else ``error``) is a ZIP archive, as an
    ``.npz`` is; else what it holds, named before NumPy reads it (NumPy would load
    an ``.npy`` as an array and answer a pickle with a hint to unpickle it)."""
    head = regular_head(path, error)
    return None if head.startswith(b"PK") else file_kind(head) or "text"


@contextlib.contextmanager
def replacing(path):
    """Yield a temporary path beside ``path``, with its extension (NumPy and
    matplotlib choose the format by it); once the block ends without an error,
    rename it onto ``path`` with the permissions ``open`` would give. On an error the
    temporary file is removed and ``path`` is untouched."""
    path = os.fspath(path)
    check_target(path)
    folder, name = os.path.split(os.path.abspath(path))
    root, ext = os.path.splitext(name)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{root}.", suffix=f".tmp{ext}")
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # as open() would make it, not private
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> None:
    """``text`` to ``path`` (:func:`replacing`)."""
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(text)


def strict_json(value):
    """``value`` (parsed JSON) with every non-finite float as None: JSON has no
    NaN."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def write_json(path: str, payload) -> None:
    """``payload`` as indented, strict JSON (a non-finite number as null); NumPy and
    JAX values as lists and numbers (:func:`replacing`)."""
    import numpy as np

    def plain(x):
        if hasattr(x, "__array__"):  # NumPy and JAX scalars and arrays
            return np.asarray(x).tolist()
        raise TypeError(f"not JSON: {type(x).__name__}")

    text = json.dumps(payload, indent=2, default=plain)
    strict = json.dumps(strict_json(json.loads(text)), indent=2, allow_nan=False)
    write_text(path, strict + "\n")
