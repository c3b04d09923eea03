"""numba's cache is keyed by the kernels' sources: a changed callee in another file is
not served from the cache of the code before it (hydrofdi/kernel_cache.py)."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

from hydrofdi.kernel_cache import KERNEL_MODULES, PACKAGE_ROOT, default_base, fingerprint, keyed_directory


def _imports_numba(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text())):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        if any(n == "numba" or n.startswith("numba.") or n == "hydrofdi.model.compiled" for n in names):
            return True
    return False


def test_the_fingerprint_names_every_module_with_kernels():
    found = sorted(p.relative_to(PACKAGE_ROOT).as_posix() for p in PACKAGE_ROOT.rglob("*.py")
                   if _imports_numba(p))
    assert found == sorted(KERNEL_MODULES)


def test_a_changed_kernel_module_changes_the_fingerprint_and_other_modules_do_not(tmp_path):
    root = tmp_path / "hydrofdi"
    shutil.copytree(PACKAGE_ROOT, root, ignore=shutil.ignore_patterns("__pycache__"))
    before = fingerprint(root)
    assert before == fingerprint(PACKAGE_ROOT) and len(before) == 16

    (root / "cli.py").write_text((root / "cli.py").read_text() + "\n# not a kernel\n")
    assert fingerprint(root) == before

    moves = root / "io" / "moves.py"  # called by io/rows.py's kernels, cached in rows' files
    moves.write_text(moves.read_text().replace("MOVE_BYTES = 24", "MOVE_BYTES = 32"))
    changed = fingerprint(root)
    assert changed != before
    moves.write_text(moves.read_text().replace("MOVE_BYTES = 32", "MOVE_BYTES = 24"))
    assert fingerprint(root) == before  # contents, not modification times


def test_the_directory_is_the_base_with_the_key_once(tmp_path, monkeypatch):
    assert keyed_directory(tmp_path, "0123456789abcdef") == str(tmp_path / "0123456789abcdef")
    assert keyed_directory(tmp_path / "0123456789abcdef", "0123456789abcdef") == str(tmp_path / "0123456789abcdef")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_base() == tmp_path / "xdg" / "hydrofdi" / "numba"
    assert keyed_directory(None, "k") == str(tmp_path / "xdg" / "hydrofdi" / "numba" / "k")
    assert keyed_directory("", "k") == str(tmp_path / "xdg" / "hydrofdi" / "numba" / "k")


CHILD = """
import os, subprocess, sys
import numpy as np
import numba.core.config
from hydrofdi.io.rows import NumberText
NumberText({"t": np.arange(3.0)})  # compiles and caches the text kernel
child = subprocess.run([sys.executable, "-c", "import hydrofdi, os; print(os.environ['NUMBA_CACHE_DIR'])"],
                       capture_output=True, text=True, check=True).stdout.strip()
print(os.environ["NUMBA_CACHE_DIR"], numba.core.config.CACHE_DIR, child)
"""


def test_a_process_and_its_children_cache_under_the_keyed_directory(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, check=True)
    directory = str(tmp_path / fingerprint())
    assert out.stdout.split() == [directory] * 3
    assert [p.name for p in tmp_path.iterdir()] == [fingerprint()]
    assert any(Path(directory).rglob("rows._tokens-*.nbi")), sorted(Path(directory).rglob("*"))[:5]


def test_numba_imported_first_is_pointed_there_too(tmp_path):
    script = ("import numba.core.config as c, hydrofdi.kernel_cache as k, os; "
              "d = k.use_keyed_cache(); print(d == c.CACHE_DIR == os.environ['NUMBA_CACHE_DIR'])")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "fresh")}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "True"
