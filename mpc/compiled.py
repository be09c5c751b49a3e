"""CasADi functions compiled to C on first use, cached by a hash of their generated code.

:func:`compiled` generates C for a ``casadi.Function`` (``casadi.CodeGenerator``; a daqp QP
solve included: daqp's headers and static library ship in the casadi wheel), compiles it with
``$CC`` (default ``gcc``, else ``cc``) ``-O2 -shared`` into the cache folder
(:func:`cache_dir`: ``$WEDGE_ENV_CACHE``, else ``$XDG_CACHE_HOME/wedge-env``, else
``~/.cache/wedge-env``) as ``<name>-<sha256 of code and command>.so`` and loads it with
``casadi.external``. A library already in the cache is loaded without compiling. Without a
compiler (or if compiling or loading fails) the function itself is returned: the same
numbers through CasADi's virtual machine. The first call in a process logs one line (logger
``mpc.compiled``) saying which path runs; :func:`path` returns it.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

_LOG = logging.getLogger(__name__)
#: compiler flags (part of the cache key)
CFLAGS = ("-O2", "-shared", "-fPIC")
_state: dict[str, str] = {}
#: id of a function -> (the function, what runs it): each function is compiled once a process
_memo: dict[int, tuple[ca.Function, ca.Function]] = {}


def cache_dir() -> Path:
    """The folder of the compiled libraries (module docstring)."""
    env = os.environ.get("WEDGE_ENV_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "wedge-env"


def compiler() -> str | None:
    """The C compiler: ``$CC`` if set (None if it is not found), else ``gcc`` or ``cc``."""
    cc = os.environ.get("CC")
    if cc is not None:
        return shutil.which(cc)
    return shutil.which("gcc") or shutil.which("cc")


def path() -> str:
    """Which path the compiled functions of this process run: ``"compiled C (...)"`` or
    ``"CasADi virtual machine (...)"`` (empty before the first :func:`compiled`)."""
    return _state.get("path", "")


def _announce(text: str) -> None:
    if "path" not in _state:
        _state["path"] = text
        _LOG.info("mpc: per-step functions run as %s", text)


def compiled(f: ca.Function) -> ca.Function:
    """``f`` as a compiled library when a compiler is at hand, else ``f`` (module docstring)."""
    hit = _memo.get(id(f))
    if hit is not None and hit[0] is f:
        return hit[1]
    g = _compile(f)
    _memo[id(f)] = (f, g)
    return g


def _compile(f: ca.Function) -> ca.Function:
    cc = compiler()
    if cc is None:
        _announce(f"CasADi virtual machine (no C compiler: CC={os.environ.get('CC', 'gcc')})")
        return f
    name = f.name()
    inc = Path(ca.__file__).parent / "include"
    lib = Path(ca.__file__).parent / "libdaqpstat.a"
    try:
        with tempfile.TemporaryDirectory(prefix="wedge-env-cg-") as tmp:
            gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            gen.add(f)
            gen.generate(tmp + os.sep)
            code = Path(tmp, f"{name}.c").read_bytes()
            links = [str(lib)] if b"daqp" in code and lib.exists() else []
            cmd = [*CFLAGS, f"-I{inc}", f"-I{inc / 'daqp'}"]
            key = hashlib.sha256(code + " ".join([*cmd, *links]).encode()).hexdigest()[:20]
            out = cache_dir() / f"{name}-{key}.so"
            if not out.exists():
                out.parent.mkdir(parents=True, exist_ok=True)
                part = out.with_suffix(f".{os.getpid()}.part")
                src = Path(tmp, f"{name}.c")
                subprocess.run(
                    [cc, *cmd, "-o", str(part), str(src), *links, "-lm"],
                    check=True,
                    capture_output=True,
                    timeout=120,
                )
                os.replace(part, out)  # atomic: a concurrent build writes the same bytes
        g = ca.external(name, str(out))
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        _announce(f"CasADi virtual machine (compiling failed: {type(exc).__name__})")
        return f
    _announce(f"compiled C ({cc}, cache {cache_dir()})")
    return g
