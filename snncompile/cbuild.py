"""Build C sources into a shared library on first use, cached per machine (used by the fused
training kernels and the chip simulator's kernel).

The cache key covers the sources, the flags, the compiler and the CPU's feature flags, so a
changed source or another machine builds afresh; the library is renamed into place atomically,
so a half-written file is never loaded. Without a compiler the caller gets a one-line reason
and keeps its pure-Python path."""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path


def compiler() -> str | None:
    """The C compiler to use ($CC, else cc, else gcc), or None."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _cpu_signature() -> str:
    try:
        flags = [ln for ln in Path("/proc/cpuinfo").read_text().splitlines()
                 if ln.startswith("flags")]
        return flags[0] if flags else platform.processor()
    except OSError:
        return platform.processor()


def cache_dir() -> Path:
    """$SNNCOMPILE_CACHE, else $XDG_CACHE_HOME/snncompile, else ~/.cache/snncompile."""
    base = os.environ.get("SNNCOMPILE_CACHE") or os.environ.get("XDG_CACHE_HOME") \
        or Path.home() / ".cache"
    return Path(base) / "snncompile"


def first_error(output: str) -> str:
    """The line of a compiler's output worth showing: the first that says "error" (gcc starts
    with "In file included from ..." when the error is in a header), else the linker's own
    reason ("region `CODE' overflowed by ..."), never collect2's "ld returned 1 exit status"
    when a better line exists; else the first line."""
    lines = output.strip().splitlines()
    useful = [line for line in lines if not line.startswith("collect2:")]
    for wanted in ("error", "overflow", "ld:"):
        found = next((line for line in useful if wanted in line.lower()), None)
        if found:
            return found
    return lines[0] if lines else ""


def build_library(name: str, sources: dict[Path, list[str]], common_flags: list[str],
                  headers: list[Path] = ()) -> Path:
    """Compile each source with its own flags plus `common_flags`, link, return the path.
    Raises subprocess.CalledProcessError (compiler output in .stderr) or OSError."""
    cc = compiler()
    if cc is None:
        raise OSError("no C compiler (set CC or install gcc)")
    key = hashlib.sha256()
    for f in sorted([*sources, *headers]):
        key.update(f.name.encode() + f.read_bytes())
    key.update(repr((cc, common_flags, sorted((str(k), v) for k, v in sources.items()),
                     _cpu_signature())).encode())
    target = cache_dir() / f"lib{name}-{key.hexdigest()[:16]}.so"
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        objects = []
        for source, flags in sources.items():
            obj = Path(tmp) / (source.name + ".o")
            subprocess.run([cc, *common_flags, *flags, "-c", str(source), "-o", str(obj)],
                           check=True, capture_output=True, text=True)
            objects.append(str(obj))
        built = Path(tmp) / target.name
        subprocess.run([cc, "-shared", *objects, "-o", str(built)], check=True,
                       capture_output=True, text=True)
        os.replace(built, target)
    return target
