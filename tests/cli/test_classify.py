"""``microtopo train`` and ``microtopo classify`` end to end, and their refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from microtopo import PointCloud
from microtopo.cli import main
from microtopo.io import read_points, write_points
from microtopo.io.tiff import read_tiff
from microtopo.learn import binary_scores
from tests.conftest import kernels_in_a_fresh_process
from tests.learn.helpers import BLOCK, small_dataset


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli-classify")
    data = small_dataset(root / "synth", seed=7)
    model = root / "model.joblib"
    argv = ["train", str(data), "-o", str(model), "--surfaces", "0", "1", "--block", str(BLOCK),
            "--n-estimators", "30", "--model", "blocks", "-q"]  # fmt: skip
    assert main(argv) == 0
    return data, model


def test_train_writes_a_model_and_refuses_to_overwrite(trained, capsys) -> None:
    data, model = trained
    assert model.is_file()
    argv = ["train", str(data), "-o", str(model), "--model", "blocks", "--block", str(BLOCK), "-q"]
    assert main(argv) == 2
    assert "already exists" in capsys.readouterr().err


def test_classify_writes_maps_and_points_that_find_the_engravings(trained, tmp_path) -> None:
    data, model = trained
    out = tmp_path / "found"
    assert main(["classify", str(model), str(data / "surface_02.ply"), "-o", str(out),
                 "--points", "-q"]) == 0  # fmt: skip
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([
        "labels.png", "labels.tif", "metadata.json", "overlay.png", "points.ply",
        "probability.png", "probability.tif",
    ])  # fmt: skip
    prob, desc = read_tiff(out / "probability.tif")
    labels, _ = read_tiff(out / "labels.tif")
    assert prob.dtype == np.float32 and labels.dtype == np.int16 and prob.shape == labels.shape
    assert desc["units"] == "mm" and desc["grid"]["rows"] == prob.shape[0]
    assert set(np.unique(labels).tolist()) <= {-1, 0, 1}
    with Image.open(out / "overlay.png") as img:
        assert img.size == (prob.shape[1], prob.shape[0])
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["threshold"] == 0.5 and meta["model"]["params"]["method"] == "etm:ghs+sf"
    assert meta["scores"]["points"]["f1"] > 0.45
    pts = read_points(out / "points.ply")
    truth = read_points(data / "surface_02.ply").labels
    assert np.array_equal(pts.fields["label_input"], truth)
    assert pts.fields["probability"].dtype == np.float32
    ok = pts.labels >= 0
    assert binary_scores(truth[ok], pts.labels[ok])["f1"] > max(0.45, 2.5 * truth.mean())


def test_classify_refuses_a_mismatched_scan(trained, tmp_path, capsys) -> None:
    data, model = trained
    scan = read_points(data / "surface_02.ply")
    metres = write_points(tmp_path / "metres.ply", PointCloud(scan.xyz, units="m"))
    assert main(["classify", str(model), str(metres), "-o", str(tmp_path / "a"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "trained on data in mm but the scan is in m" in err and err.count("\n") == 1
    coarse = write_points(tmp_path / "coarse.ply", scan.subset(np.arange(0, len(scan), 16)))
    assert main(["classify", str(model), str(coarse), "-o", str(tmp_path / "b"), "-q"]) == 2
    assert "coarser than the model's resolution" in capsys.readouterr().err
    not_a_model = tmp_path / "model.joblib"
    not_a_model.write_text("not a model")
    argv = ["classify", str(not_a_model), str(data / "surface_02.ply"), "-o", str(tmp_path / "c")]
    assert main([*argv, "-q"]) == 2
    assert "not a microtopo model in the safe format" in capsys.readouterr().err
    # the model loads while the scan is read: a broken scan, or both broken, is one line too
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n")
    for m in (model, not_a_model):
        assert main(["classify", str(m), str(broken), "-o", str(tmp_path / "d"), "-q"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "broken.ply" in err and "Traceback" not in err
    assert not any((tmp_path / n).exists() for n in "abcd")


def test_classify_refuses_an_existing_output(trained, tmp_path, capsys) -> None:
    data, model = trained
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    argv = ["classify", str(model), str(data / "surface_02.ply"), "-o", str(out), "-q"]
    assert main(argv) == 2
    assert "already exists" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"


def test_a_multi_scale_model_trains_and_classifies(trained, tmp_path) -> None:
    data, _ = trained
    model, out = tmp_path / "ms.joblib", tmp_path / "found"
    argv = ["train", str(data), "-o", str(model), "--surfaces", "0", "1", "--block", str(BLOCK),
            "--n-estimators", "30", "--method", "etm_ms:ghs+sf", "--model", "blocks",
            "-q"]  # fmt: skip
    assert main(argv) == 0
    assert main(["classify", str(model), str(data / "surface_02.ply"), "-o", str(out),
                 "--points", "-q"]) == 0  # fmt: skip
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["model"]["params"]["method"] == "etm_ms:ghs+sf"
    assert meta["model"]["params"]["representations"] == ["etm_ms"]
    assert meta["scores"]["points"]["f1"] > 0.45


def test_a_dense_model_is_the_default_and_classifies_every_pixel(trained, tmp_path, capsys):
    data, _ = trained
    model, out = tmp_path / "dense.joblib", tmp_path / "found"
    argv = ["train", str(data), "-o", str(model), "--surfaces", "0", "1", "--pixels", "800",
            "--n-estimators", "20", "-q"]  # fmt: skip
    assert main(argv) == 0
    assert main(["classify", str(model), str(data / "surface_02.ply"), "-o", str(out),
                 "--points", "-q"]) == 0  # fmt: skip
    meta = json.loads((out / "metadata.json").read_text())
    params = meta["model"]["params"]
    assert params["kind"] == "dense" and params["scales_source"] == "auto"
    assert len(params["scale_selection"]["scores"]) == 3 and meta["stride"] is None
    assert meta["threshold"] == params["threshold"]
    assert meta["scores"]["points"]["roc_auc"] > 0.75
    prob, _ = read_tiff(out / "probability.tif")
    assert np.isfinite(prob).mean() > 0.5
    bad = ["train", str(data), "-o", str(tmp_path / "x.joblib"), "--block", str(BLOCK), "-q"]
    assert main(bad) == 2
    assert "--model blocks" in capsys.readouterr().err
    scales = ["train", str(data), "-o", str(tmp_path / "y.joblib"), "--scales", "0.1,-2", "-q"]
    with pytest.raises(SystemExit) as exc:
        main(scales)
    assert exc.value.code == 2 and "--scales" in capsys.readouterr().err


@pytest.mark.parametrize("own_process", [False, True])
def test_only_the_command_itself_warms_up_waits_for_it_and_freezes_the_heap(
    trained, tmp_path, monkeypatch, own_process
) -> None:
    import gc
    import sys
    import threading

    import microtopo.learn

    ran: list[str] = []

    def task() -> None:
        ran.append(threading.current_thread().name)

    monkeypatch.setattr(microtopo.learn, "warm_up", lambda: task)
    data, model = trained
    argv = ["classify", str(model), str(data / "surface_02.ply"), "-o", str(tmp_path / "o"), "-q"]
    frozen_before = gc.get_freeze_count()
    if own_process:
        monkeypatch.setattr(sys, "argv", ["microtopo", *argv])
        before = gc.get_threshold()
        try:
            assert main() == 0
            frozen = gc.get_freeze_count()  # left out of the last collection, at exit
        finally:
            gc.set_threshold(*before)
            gc.unfreeze()
    else:
        assert main(argv) == 0
        frozen = gc.get_freeze_count()
    assert ran == (["microtopo-warm-up"] if own_process else [])
    assert (frozen > frozen_before) == own_process
    assert not any(t.name == "microtopo-warm-up" for t in threading.enumerate())


def test_the_warm_up_loads_the_dense_kernels() -> None:
    """In a fresh process (where no kernel is loaded yet): the task drops its errors, so
    check what it loaded."""
    code = (
        "import microtopo.topography as t\n"
        "t.kernels_cached = lambda: True  # compile them if this checkout has not yet\n"
        "from microtopo.features import _kernels as f\n"
        "from microtopo.learn import _kernels as k\n"
        "from microtopo.learn import warm_up\n"
        "kernels = [k.forest_raw, f.coarse_features, f.colour_features, f.scale_features]\n"
        "assert not any(x.signatures for x in kernels)\n"
        "warm_up()()\n"
        "print([len(x.signatures) for x in kernels])\n"
    )
    assert kernels_in_a_fresh_process(code).split() == ["[1,", "1,", "1,", "1]"]
