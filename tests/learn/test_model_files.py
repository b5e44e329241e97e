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


def _calls(module: str, name: str, args: list[object]) -> dict[str, object]:
    """A skops node that calls ``module.name(*args)`` when the file is loaded (skops'
    ``ConstructorFromReduceNode``), as a crafted file can hold."""
    import json

    def node(value: object) -> dict[str, object]:
        if isinstance(value, dict):
            empty = {"__class__": "list", "__module__": "builtins", "__loader__": "ListNode"}
            return {"__class__": "dict", "__module__": "builtins", "__loader__": "DictNode",
                    "content": {}, "key_types": {**empty, "content": []}}  # fmt: skip
        return {"__class__": "str", "__module__": "builtins", "__loader__": "JsonNode",
                "content": json.dumps(value), "is_json": True}  # fmt: skip

    return {"__class__": name, "__module__": module, "__loader__": "ConstructorFromReduceNode",
            "content": {"__class__": "tuple", "__module__": "builtins",
                        "__loader__": "TupleNode", "content": [node(a) for a in args]}}  # fmt: skip


def test_a_skops_file_calling_a_function_of_a_trusted_package_is_refused(tmp_path: Path) -> None:
    """Trusting whole packages is not enough: a file can name a NumPy function that runs
    its argument (``numpy.testing``'s ``runstring``), and skops calls it."""
    import json
    import zipfile

    import skops.io as sio

    marker = tmp_path / "ran"
    clean = tmp_path / "clean.skops"
    sio.dump({"format": "microtopo-model", "format_version": 2, "params": {}}, clean)
    with zipfile.ZipFile(clean) as z:
        schema = json.loads(z.read("schema.json"))
    code = f"open({str(marker)!r}, 'w').close()"
    schema["content"]["estimator"] = _calls("numpy.testing._private.utils", "runstring",
                                            [code, {}])  # fmt: skip
    path = tmp_path / "shared.skops"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("schema.json", json.dumps(schema))
    with pytest.raises(FileFormatError, match="runstring"):
        load_model(path)
    assert not marker.exists()


@pytest.mark.parametrize("classifier", ["rusboost", "imblearn-rusboost", "hgb", "balanced-rf"])
def test_every_classifier_offered_saves_only_model_types(classifier: str) -> None:
    """:data:`MODEL_TYPES` is exact: what each ``--classifier`` holds once fitted, no more."""
    import numpy as np
    import skops.io as sio

    from microtopo.learn import make_classifier
    from microtopo.learn.classify import MODEL_TYPES

    if classifier.startswith(("imblearn", "balanced")):
        pytest.importorskip("imblearn")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 3))
    y = (x[:, 0] > 0.5).astype(int)
    size = {"max_iter" if classifier == "hgb" else "n_estimators": 3}
    est = make_classifier(classifier, **size).fit(x, y)
    assert set(sio.get_untrusted_types(data=sio.dumps(est))) <= MODEL_TYPES
