"""`hydrofdi reproduce`: charts that open offline and the comparison table."""

import subprocess
import sys


def test_reproduce_writes_offline_charts_and_the_table(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hydrofdi.cli", "reproduce", "--out-dir", str(tmp_path),
                           "--only", "fig8.8a", "--only", "fig8.7"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = {line.split(" | ")[1]: line.split(" | ") for line in proc.stdout.splitlines()
            if line.startswith("8.")}
    assert rows["fig8.8a"][2] == "170"  # the thesis's iteration, quoted beside ours
    assert rows["fig8.8a"][3] == "-"  # as written (m/s) the thesis test never fires
    assert int(rows["fig8.8a"][4]) >= 150  # read in mm/s: after the onset at sample 150
    assert rows["fig8.7"][5] == "-"  # no fault: the monitor stays silent
    html = (tmp_path / "fig8.8a.html").read_text()
    assert 'src="plotly.min.js"' in html and "cdn.plot.ly" not in html
    assert '"showSendToCloud": false' in html and '"displaylogo": false' in html  # no cloud button
    assert (tmp_path / "plotly.min.js").stat().st_size > 1_000_000
    assert (tmp_path / "table.md").read_text().startswith("fig | scenario | thesis")
