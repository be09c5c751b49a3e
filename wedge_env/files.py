"""Reading files the project may not have written: one bounded JSON loader, one npz reader.

Every file the project reads back (``policy.json``, ``run.json``, ``vecnormalize.json``,
``checkpoint.json``, ``benchmark_meta.json`` and episode records, sweep ``trial.json``) goes
through :func:`read_json`; arrays (``policy.npz``, benchmark episode arrays) through
:func:`read_npz`. What they guarantee before a caller sees a value:

- sizes are bounded before anything is parsed or decompressed (:data:`MAX_JSON_BYTES`,
  per-array byte limits checked against the ``.npy`` header, not the zip directory alone);
- JSON nesting is bounded (:data:`MAX_JSON_DEPTH`): a file of 200 000 ``[`` is a
  ``ValueError``, not a ``RecursionError``;
- every ``"env_id"`` field, at any depth, is an id registered by :mod:`wedge_env` written
  without a module part (:func:`wedge_env.registration.checked_env_id`): gymnasium imports the
  part before ``:`` of ``"module:Name-v0"``, so such a value would choose code to run;
- nothing is unpickled (``allow_pickle=False``), imported or evaluated.

Errors are ``FileNotFoundError`` / ``ValueError`` with one line naming the file (and the field).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .registration import checked_env_id

#: largest JSON file read [bytes] (the project's own: < 1 MB)
MAX_JSON_BYTES = 16 << 20
#: deepest nesting of arrays / objects accepted (the project's own files: <= 6)
MAX_JSON_DEPTH = 32
#: largest npz file and largest array in it [bytes] (defaults of :func:`read_npz`)
MAX_NPZ_BYTES = 64 << 20
MAX_ARRAY_BYTES = 16 << 20
#: the key whose values are env ids in every project file
ENV_ID_KEY = "env_id"


def read_json(path: str | Path, what: str = "JSON file", max_bytes: int = MAX_JSON_BYTES) -> dict:
    """The JSON object in ``path``, checked as the module docstring says.

    ``what`` names the kind of file in the errors (``"policy metadata file"``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    if path.stat().st_size > max_bytes:
        raise ValueError(f"{what} {path}: larger than {max_bytes} bytes")
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except RecursionError:
        raise ValueError(f"{what} {path}: nested deeper than {MAX_JSON_DEPTH} levels") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} {path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{what} {path}: not a JSON object")
    check_document(doc, f"{what} {path}")
    return doc


def check_document(doc: Any, source: str) -> None:
    """``ValueError`` naming ``source`` and the field if ``doc`` is nested deeper than
    :data:`MAX_JSON_DEPTH` or holds an ``"env_id"`` that is not a wedge_env id (iterative: no
    recursion on a deep document)."""
    stack: list[tuple[Any, str, int]] = [(doc, "", 1)]
    while stack:
        node, where, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            raise ValueError(f"{source}: nested deeper than {MAX_JSON_DEPTH} levels at {where!r}")
        if isinstance(node, dict):
            for key, value in node.items():
                field = f"{where}.{key}" if where else str(key)
                if key == ENV_ID_KEY:
                    checked_env_id(value, source, field)
                if isinstance(value, dict | list):
                    stack.append((value, field, depth + 1))
        elif isinstance(node, list):
            for i, value in enumerate(node):
                if isinstance(value, dict | list):
                    stack.append((value, f"{where}[{i}]", depth + 1))


def read_npz(
    path: str | Path,
    names: Sequence[str] | None = None,
    what: str = "array file",
    max_bytes: int = MAX_NPZ_BYTES,
    max_array_bytes: int = MAX_ARRAY_BYTES,
    finite: bool = True,
) -> dict[str, np.ndarray]:
    """The float arrays ``names`` of the npz ``path`` (``None``: every member), with finite
    values only if ``finite``.

    Each member's size is checked in the zip directory and its ``.npy`` header (dtype, shape)
    before its data is read: a header claiming shape ``(2**36, 13)`` is refused, not
    allocated. Plain numeric arrays only (``allow_pickle=False``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    if path.stat().st_size > max_bytes:
        raise ValueError(f"corrupt {what} {path}: larger than {max_bytes} bytes")
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            members = {i.filename: i for i in zf.infolist()}
            if names is None:
                names = [m[: -len(".npy")] for m in members if m.endswith(".npy")]
            for name in names:
                info = members.get(f"{name}.npy")
                if info is None:
                    raise ValueError(f"missing array {name!r}")
                if info.file_size > max_array_bytes:
                    raise ValueError(f"array {name!r} of {info.file_size} bytes is too large")
                with zf.open(info) as fh:
                    arrays[name] = _read_array(fh, name, info.file_size, max_array_bytes)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ValueError(f"corrupt {what} {path}: {exc}") from None
    for k, a in arrays.items():
        if a.dtype.kind != "f" or (finite and not np.all(np.isfinite(a))):
            raise ValueError(f"corrupt {what} {path}: array {k!r} not finite floats")
    return arrays


def _read_array(fh, name: str, member_bytes: int, max_array_bytes: int) -> np.ndarray:
    """One ``.npy`` member whose header was checked first (float dtype, size within the member
    and the limit)."""
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, fortran, dtype = fmt.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, fortran, dtype = fmt.read_array_header_2_0(fh)
    else:
        raise ValueError(f"array {name!r}: unsupported .npy version {version}")
    if dtype.kind != "f" or dtype.hasobject:
        raise ValueError(f"array {name!r}: dtype {dtype} is not a float type")
    count = 1
    for n in shape:
        count *= int(n)
    nbytes = count * dtype.itemsize
    if nbytes > min(member_bytes, max_array_bytes):
        raise ValueError(
            f"array {name!r}: header claims shape {tuple(shape)} ({nbytes} bytes), more than "
            f"the member holds or the limit of {max_array_bytes} bytes"
        )
    data = fh.read(nbytes)
    if len(data) != nbytes:
        raise ValueError(f"array {name!r}: truncated data")
    order = "F" if fortran else "C"
    return np.frombuffer(data, dtype=dtype).reshape(shape, order=order).copy()
