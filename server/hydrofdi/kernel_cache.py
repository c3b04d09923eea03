"""numba's on-disk cache, kept apart for each version of hydrofdi's compiled kernels.

numba checks a cached kernel against its own source file only (that file's size
and modification time). A kernel whose callee lives in another file (the observer
and the integrator call ``model/plant.py``'s kernels, ``io/rows.py`` the moves of
``io/moves.py``) would load the machine code compiled before that callee changed:
after a ``git pull`` or an upgrade in place, old code can run without any sign of it.

So the cache directory is keyed by a fingerprint of the contents of every module
that holds or builds kernels (``KERNEL_MODULES``): numba caches under
``$NUMBA_CACHE_DIR/<fingerprint>``, by default ``~/.cache/hydrofdi/numba/<fingerprint>``
(``$XDG_CACHE_HOME`` if set). A change to any of those modules starts a new
directory, and every kernel compiles once more. Other modules (the API, the CLI)
do not touch the fingerprint. Processes started from this one inherit the keyed
directory as it is. A directory numba cannot write to makes it fall back to its
own places (``__pycache__`` beside the sources), as before.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from typing import Any

ENV = "NUMBA_CACHE_DIR"
PACKAGE_ROOT = Path(__file__).resolve().parent

#: The modules that import numba or hydrofdi.model.compiled's njit (kernels, intrinsics),
#: relative to the package; tests/test_kernel_cache.py checks that it names every one.
#: A constant a kernel takes from a module outside it is outside the fingerprint too.
KERNEL_MODULES = (
    "detect/calibrate.py",
    "detect/cusum.py",
    "detect/sprt.py",
    "io/fastjson.py",
    "io/gather.py",
    "io/message_walk.py",
    "io/moves.py",
    "io/rows.py",
    "model/balances.py",
    "model/compiled.py",
    "model/filters.py",
    "model/integrate.py",
    "model/plant.py",
    "monitor/block_stage.py",
    "monitor/contract.py",
    "monitor/horizons.py",
    "monitor/thesis_chart.py",
    "observe/observer.py",
    "observe/velocity.py",
)


def fingerprint(root: Path = PACKAGE_ROOT, modules: tuple[str, ...] = KERNEL_MODULES) -> str:
    """16 hex digits from the names and contents of ``modules`` under ``root``."""
    digest = hashlib.blake2b(digest_size=8)
    for name in modules:
        path = root / name
        digest.update(name.encode() + b"\0")
        digest.update(path.read_bytes() if path.exists() else b"(missing)")
        digest.update(b"\0")
    return digest.hexdigest()


def default_base() -> Path:
    cache_home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(cache_home) / "hydrofdi" / "numba"


def keyed_directory(base: str | os.PathLike | None, key: str) -> str:
    """``base/key``; ``base`` as it is if it already ends in ``key`` (a child process's)."""
    base_path = Path(base) if base else default_base()
    return str(base_path if base_path.name == key else base_path / key)


def use_keyed_cache() -> str:
    """Point numba's cache at the directory of this version's kernels (before any kernel
    is defined); return that directory."""
    directory = keyed_directory(os.environ.get(ENV), fingerprint())
    os.environ[ENV] = directory
    config: Any = sys.modules.get("numba.core.config")  # a module: its settings are not declared
    if config is not None:  # numba imported before hydrofdi: it has read the variable already
        config.CACHE_DIR = directory
    return directory
