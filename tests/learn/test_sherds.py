"""Real labelled scans: the SnowVision sherds, converted by tools/sherds_to_ply.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from microtopo.io import read_points
from microtopo.learn import classify, dataset_surfaces, train
from microtopo.learn.metrics import probability_scores
from tests.conftest import REAL_DATA

pytestmark = pytest.mark.realdata

TOOL = Path(__file__).resolve().parents[2] / "tools" / "sherds_to_ply.py"
#: The four smallest sherds (25-50 k points each).
SMALL = ["164-71-2-4", "164-48-1-3", "164-48-1-2", "164-71-2-3"]


def _tool():
    spec = importlib.util.spec_from_file_location("sherds_to_ply", TOOL)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def sherds_raw() -> Path:
    root = REAL_DATA / "snowvision-sherds-train"
    if not (root / "xyz").is_dir():
        pytest.skip(f"the sherds are not in {root}")
    return root


@pytest.fixture(scope="module")
def sherds(sherds_raw, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sherds")
    _tool().convert_all(sherds_raw, out, SMALL)
    return out


def test_the_converter_registers_labels_and_depth(sherds_raw, sherds) -> None:
    from PIL import Image

    tool = _tool()
    assert tool.sherd_ids(sherds_raw)[:1] == ["164-100-1-1"]
    for name in SMALL[:2]:
        cloud = read_points(sherds / f"{name}.ply")
        assert cloud.units == "mm" and set(np.unique(cloud.labels).tolist()) == {0, 1}
        assert 0.05 < cloud.labels.mean() < 0.45
        # the depth PNG of the same raster correlates with the points' z (SOURCE.md: 0.9996)
        depth = np.asarray(Image.open(sherds_raw / "depth" / f"{name}.png"), dtype=float)
        h, w = depth.shape[:2]
        x, y, z = cloud.xyz.T
        j = np.clip(np.floor((x - x.min()) / tool.PIXEL_MM).astype(int), 0, w - 1)
        i = np.clip(h - 1 - np.floor((y - y.min()) / tool.PIXEL_MM).astype(int), 0, h - 1)
        d = depth[i, j] if depth.ndim == 2 else depth[i, j, 0]
        keep = d > 0
        assert abs(np.corrcoef(d[keep], z[keep])[0, 1]) > 0.99


@pytest.mark.slow
def test_a_dense_model_beats_the_raw_topography_on_a_held_out_sherd(sherds) -> None:
    surfaces = dataset_surfaces(sherds)
    held = next(s for s in surfaces if s.name == SMALL[-1])
    model = train([s for s in surfaces if s is not held], pixels=3000)
    cloud = held.read()
    result = classify(model, cloud)
    auc = probability_scores(cloud.labels, result.at_points()["probability"])["roc_auc"]
    topo = result.maps.at_points(["topography"])["topography"]
    raw = probability_scores(cloud.labels, -np.asarray(topo, dtype=float))["roc_auc"]
    assert auc > raw + 0.01  # three small training sherds only (20: see benchmarks)
