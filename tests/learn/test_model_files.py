"""Model files cannot run code (issue 21): skops, not pickle; foreign types refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from microtopo.errors import FileFormatError
from microtopo.learn import load_model


class Payload:
    """Runs code when unpickled (``__reduce__``) or rebuilt by skops (``__setstate__``)."""

    marker: Path

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (Path.touch, (self.marker,))

    def __setstate__(self, state):  # type: ignore[no-untyped-def]
        Path(state["marker"]).touch()


def _payload(marker: Path) -> Payload:
    p = Payload()
    p.marker = marker
    return p


def test_a_pickle_with_a_payload_is_refused_without_running_it(tmp_path: Path) -> None:
    import joblib

    marker = tmp_path / "ran"
    path = tmp_path / "model.joblib"
    joblib.dump({"format": "microtopo-model", "estimator": _payload(marker)}, path)
    with pytest.raises(FileFormatError, match="--trust"):
        load_model(path)
    assert not marker.exists()
    with pytest.raises(FileFormatError):  # trusted, it runs: what --trust means
        load_model(path, trust=True)
    assert marker.exists()


def test_a_skops_file_naming_foreign_types_is_refused(tmp_path: Path) -> None:
    import skops.io as sio

    marker = tmp_path / "ran"
    path = tmp_path / "model.skops"
    payload = {"format": "microtopo-model", "format_version": 2, "params": {}}
    payload["estimator"] = _payload(marker)
    sio.dump(payload, path)
    with pytest.raises(FileFormatError, match="not model data"):
        load_model(path)
    assert not marker.exists()


def test_classify_refuses_a_model_file_with_a_payload(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import joblib

    from microtopo.cli import main

    marker = tmp_path / "ran"
    model = tmp_path / "shared.joblib"
    joblib.dump({"format": "microtopo-model", "estimator": _payload(marker)}, model)
    scan = tmp_path / "scan.xyz"
    scan.write_text("".join(f"{i % 30} {i // 30} 0\n" for i in range(900)))
    code = main(["classify", str(model), str(scan), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "--trust" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists() and not (tmp_path / "out").exists()
