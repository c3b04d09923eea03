"""`hydrofdi reproduce`: the reading, the table, ``--json``, and charts that open offline."""

import dataclasses
import json
import subprocess
import sys

import pytest

from hydrofdi.analysis.reproduce import DEFAULT_READING, Reading, run_scenario
from hydrofdi.errors import ParameterError
from hydrofdi.model.scenarios import load_scenario


def _reproduce(tmp_path, *names, json_out=False):
    args = [sys.executable, "-m", "hydrofdi.cli", "reproduce", "--out-dir", str(tmp_path)]
    for name in names:
        args += ["--only", name]
    proc = subprocess.run(args + (["--json"] if json_out else []), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    return out, json.loads(_reproduce(out, "fig8.8a", "fig8.7", "fig8.18", "fig8.11", json_out=True))


def test_json_names_every_choice_of_the_reading(reproduced):
    _, doc = reproduced
    reading = doc["reading"]
    fields = [f.name for f in dataclasses.fields(Reading)]
    assert all(name in reading and name in reading["meaning"] for name in fields)
    assert Reading(**{k: reading[k] for k in fields}) == DEFAULT_READING  # the default is what ran


def test_json_has_one_row_per_figure_with_its_own_why(reproduced):
    _, doc = reproduced
    rows = {r["figure"]: r for r in doc["rows"]}
    assert sorted(rows) == ["8.11", "8.18", "8.7", "8.8a"]
    assert rows["8.8a"]["scenario"] == "fig8.8a" and rows["8.8a"]["thesis_iteration"] == 170
    assert rows["8.7"]["thesis_iteration"] is None and rows["8.7"]["iteration"] is None  # no fault, no alarm
    assert rows["8.7"]["monitor_iteration"] is None
    for figure in ("8.8a", "8.18"):  # docs/decisions/011-thesis-reading.md claims these two within 2x of the thesis
        row = rows[figure]
        assert 0.5 <= row["iteration"] / row["thesis_iteration"] <= 2, row
        assert str(row["iteration"]) in row["why"] and "within 2×" in row["why"]
    assert "outside 2×" in rows["8.11"]["why"] and "transients" in rows["8.11"]["why"]
    assert len({r["why"] for r in doc["rows"]}) == len(doc["rows"])  # a why specific to each row


def test_the_table_and_the_json_agree(reproduced, tmp_path):
    out, doc = reproduced
    assert json.loads((out / "table.json").read_text()) == doc
    text = _reproduce(tmp_path, "fig8.8a")
    rows = [line.split(" | ") for line in text.splitlines() if line.startswith("8.8a")]
    expected = next(r for r in doc["rows"] if r["figure"] == "8.8a")
    assert rows[0][2] == "170" and rows[0][3] == str(expected["iteration"])


def test_charts_open_offline_with_both_lines_named_and_styled_apart(reproduced):
    out, _ = reproduced
    html = (out / "fig8.8a.html").read_text()
    assert 'src="plotly.min.js"' in html and "cdn.plot.ly" not in html
    assert '"showSendToCloud": false' in html and '"displaylogo": false' in html
    assert (out / "plotly.min.js").stat().st_size > 1_000_000
    assert "L0, eq. 7.25" in html and "L1, eq. 7.26" in html
    assert "thesis test: fault at iteration" in html and "monitor: fault at iteration" in html


def test_a_reading_applies_to_every_figure_and_refuses_unknown_choices():
    with pytest.raises(ParameterError, match="one of m/s, cm/s, mm/s"):
        Reading(unit="in/s")
    sc = load_scenario("fig8.8a")
    as_written = run_scenario(sc, dataclasses.replace(DEFAULT_READING, unit="m/s"), with_monitor=False)
    assert as_written.iteration is None  # in m/s the lines outrun the residual: never fires
    signed = run_scenario(sc, dataclasses.replace(DEFAULT_READING, sign="observed-measured"), with_monitor=False)
    default = run_scenario(sc, DEFAULT_READING, with_monitor=False)
    assert default.iteration < signed.iteration  # a pressure rise makes measured − observed positive


def test_the_table_says_in_words_why_a_cell_has_no_number(reproduced):
    out, doc = reproduced
    lines = {line.split(" | ")[0]: line.split(" | ") for line in (out / "table.md").read_text().splitlines()}
    healthy = lines["8.7"]  # no fault: the thesis quotes no count, and neither test decides one
    assert healthy[2] == "thesis quotes none" and healthy[3] == "no fault, none" and healthy[4] == "no fault, none"
    assert all(cell != "-" for line in lines.values() for cell in line[:6]), lines


def test_charts_label_the_onset_the_lead_in_and_an_early_crossing(reproduced):
    out, doc = reproduced
    html = (out / "fig8.8a.html").read_text()
    assert "fault onset (" in html and "m ≤ 0: the lead-in" in html
    row = next(r for r in doc["rows"] if r["figure"] == "8.18")
    assert row["iteration"] < row["onset_iteration"], row  # the crossing the chart must explain
    early = (out / "fig8.18.html").read_text()
    assert f"crosses {row['onset_iteration'] - row['iteration']} iterations before the onset" in early
    assert "sees 10 samples ahead, into the fault" in early
