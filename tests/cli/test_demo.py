import json

from microtopo.cli import main


def test_demo_writes_maps_and_figure(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--n-points", "60000"]) == 0
    stdout = capsys.readouterr().out
    assert str(out.resolve()) in stdout and "overview.png" in stdout
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["demo"] is True and meta["n_points"] == 60000 and meta["units"] == "mm"
    assert meta["has_labels"] and meta["has_rgb"]
    for name in ("overview.png", "valleys.tif", "topography.png", "labels.tif", "color.png"):
        assert (out / name).stat().st_size > 0


def test_demo_replaces_its_own_previous_output_only(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--n-points", "20000", "-q"]) == 0
    assert main(["demo", "-o", str(out), "--n-points", "20000", "-q", "--seed", "1"]) == 0
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    assert main(["demo", "-o", str(other), "--n-points", "20000", "-q"]) == 2
    assert (other / "notes.txt").read_text() == "keep me"
    assert "--overwrite" in capsys.readouterr().err
