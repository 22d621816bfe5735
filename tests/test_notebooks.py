"""Every notebooks/*.py (jupytext percent format) runs top to bottom with fast settings."""

import pathlib
import runpy

import jupytext
import matplotlib
import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("*.py"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, cmu_dir, tmp_path, monkeypatch):
    nb = jupytext.read(path)
    assert sum(c.cell_type == "code" for c in nb.cells) >= 2, "expected a percent-format notebook with code cells"
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    monkeypatch.setenv("LOCOJAX_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("LOCOJAX_CMU_DATA", str(cmu_dir))
    monkeypatch.chdir(tmp_path)
    try:
        runpy.run_path(str(path), run_name="__main__")
    finally:
        plt.close("all")
    if path.stem == "mocap_tour":
        assert {p.name for p in tmp_path.glob("*.png")} == {"mocap_tour_angles.png", "mocap_tour_skeleton.png"}
    if path.stem == "identification_tour":
        assert {p.name for p in tmp_path.glob("*.png")} == {
            f"identification_tour_{name}.png" for name in ("singular_values", "stability", "outputs")}
    if path.stem == "paper_examples":
        written = {p.name for p in tmp_path.iterdir()}
        assert {"paper_example1.html", "paper_example2.html", "paper_example2_angles.png"} <= written
