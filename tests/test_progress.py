"""Progress bars: shown on a terminal for `simulate` and `analyze` when they take over a second, never in a pipe."""

from __future__ import annotations

import io
import os
import pty
import subprocess
import sys

import pytest

from hydrofdi import progress
from hydrofdi.model.commands import parse_command
from hydrofdi.model.params import preset
from hydrofdi.model.simulate import simulate


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _on_a_terminal(*args: str) -> tuple[int, str]:
    """Run the CLI with stderr on a pseudo-terminal; (exit code, what the terminal showed)."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "hydrofdi.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=follower)
    os.close(follower)
    shown = b""
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        shown += data
    os.close(leader)
    return proc.wait(timeout=600), shown.decode(errors="replace")


def test_simulate_and_analyze_show_a_bar_on_a_terminal(tmp_path):
    out = tmp_path / "long.mcap"
    # 30 min: long enough for both to take over a second (60 s did until the simulator was
    # compiled, 10 min until the observer was inlined: its analysis now takes under a second).
    code, shown = _on_a_terminal("simulate", "--duration", "1800", "--command", "square:0.3:2.1577:0.4635",
                                 "--out", str(out))
    assert code == 0 and "simulating 1800 s [" in shown and "100%" in shown
    code, shown = _on_a_terminal("analyze", str(out))
    assert code == 0 and f"analysing {out} [" in shown and "100%" in shown


def test_no_bar_when_stderr_is_a_pipe(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hydrofdi.cli", "simulate", "--duration", "20",
                           "--out", str(tmp_path / "r.mcap")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stderr == ""


def test_the_bar_waits_a_second_then_fills(monkeypatch):
    terminal = _Terminal()
    bar = progress.ProgressBar(terminal, "working")
    bar.update(0.5)
    assert terminal.getvalue() == ""  # under a second: nothing
    monkeypatch.setattr(progress, "SHOW_AFTER_S", 0.0)
    bar.update(0.5)
    bar.update(1.0)
    bar.close()
    assert terminal.getvalue().endswith("] 100%\n") and "working [" in terminal.getvalue()


def test_simulate_reports_progress_up_to_one_in_order():
    seen: list[float] = []
    simulate(preset("thesis-sim"), parse_command("square:0.3:2.0"), [], 5.0, progress=seen.append)
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0) and len(seen) > 3
