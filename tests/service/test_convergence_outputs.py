"""`paintfarm convergence`'s outputs: the CSV and the table hold every point, and a machine
without matplotlib (the `bench` extra; the tests install it) still gets them, with the plot named as not drawn."""
import csv
import sys

from service.jobs.convergence import Curve, write_outputs


def _curves():
    return [Curve("default", [(1.0, 4, 0.5, 0.55), (2.0, 8, 0.25, 0.26)]),
            Curve("path", [(1.5, 4, 1.0, 0.9)])]


def _check(out):
    rows = list(csv.DictReader(open(out / "convergence.csv")))
    assert [(r["configuration"], r["spp"]) for r in rows] == [("default", "4"), ("default", "8"),
                                                              ("path", "4")]
    table = (out / "convergence.md").read_text()
    assert "| default | 8 | 2.00 | 0.25 | 0.5 | 1.04 |" in table
    assert "| path | 4 | 1.50 | 1 | 1.5 | 0.90 |" in table


def test_outputs_without_matplotlib(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    write_outputs(_curves(), str(tmp_path), 2)
    _check(tmp_path)
    assert not (tmp_path / "convergence.png").exists()
    assert "convergence.png: not drawn (matplotlib is not installed" in capsys.readouterr().err


def test_outputs_with_the_plot(tmp_path):
    write_outputs(_curves(), str(tmp_path), 2)
    _check(tmp_path)
    assert (tmp_path / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
