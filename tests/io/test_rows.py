"""CSV lines from columns of numbers: every value reads back to the same double."""

from __future__ import annotations

import csv
import io

import numpy as np

from hydrofdi.io.rows import csv_lines


def _parsed(data: memoryview) -> list[list[str]]:
    text = bytes(data).decode()
    assert text.endswith("\r\n") and "\r\n\r\n" not in text
    return list(csv.reader(io.StringIO(text, newline="")))


def test_every_number_reads_back_to_the_same_double():
    rng = np.random.default_rng(7)
    extremes = [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1.7976931348623157e308, 0.1, 1e-7,
                123456789012345680.0, 1 / 3]
    a = np.concatenate([extremes, rng.normal(size=500) * 10.0 ** rng.integers(-12, 12, 500)])
    b = rng.uniform(-1e7, 1e7, len(a))
    rows = _parsed(csv_lines([a, b]))
    assert len(rows) == len(a)
    back = np.array([[float(x) for x in row] for row in rows])
    assert np.array_equal(back[:, 0], a) and np.array_equal(back[:, 1], b)
    assert np.array_equal(np.signbit(back[:, 0]), np.signbit(a))  # -0.0 stays negative


def test_nan_and_infinity_are_written_nan_and_labels_close_each_row():
    a = np.array([1.5, np.nan, np.inf, -np.inf, 2.0])
    labels = np.array(["NORMAL", "FAULT", "FAULT", "CALIBRATING", "NORMAL"])
    rows = _parsed(csv_lines([a, np.arange(5.0)], labels))
    assert rows == [["1.5", "0.0", "NORMAL"], ["nan", "1.0", "FAULT"], ["nan", "2.0", "FAULT"],
                    ["nan", "3.0", "CALIBRATING"], ["2.0", "4.0", "NORMAL"]]


def test_one_column_and_booleans():
    rows = _parsed(csv_lines([np.array([True, False, True])]))
    assert rows == [["1.0"], ["0.0"], ["1.0"]]
