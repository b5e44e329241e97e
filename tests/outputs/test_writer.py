"""The file jobs of an output folder: the order files are begun in."""

from __future__ import annotations

from pathlib import Path

from microtopo.outputs._writer import FileJobs


def test_a_figure_first_then_the_files_then_their_previews(tmp_path: Path) -> None:
    begun: list[str] = []
    jobs = FileJobs(tmp_path)

    def job(name: str):
        return lambda path: (begun.append(name), path.write_text(name))

    jobs.add("a.tif", job("a.tif"))
    jobs.add("a.png", job("a.png"), "preview")
    jobs.add("b.tif", job("b.tif"))
    jobs.add("overview.png", job("overview.png"), "figure")
    jobs.add("b.png", job("b.png"), "preview")
    names = jobs.run(quiet=True, workers=1)
    assert begun == ["overview.png", "a.tif", "b.tif", "a.png", "b.png"]
    assert names == ["a.tif", "a.png", "b.tif", "overview.png", "b.png"]  # as added
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
    assert set(jobs.seconds) == set(names)


def test_the_maps_previews_are_begun_after_the_full_size_files(tmp_path, monkeypatch) -> None:
    import numpy as np

    import microtopo
    from microtopo.outputs import _writer, write_maps

    begun: list[str] = []
    original = _writer.FileJobs.run

    def record(name, write):
        return lambda path: (begun.append(name), write(path))

    def one_thread(self: FileJobs, **kw: object) -> list[str]:
        self.jobs = [(name, record(name, write), kind) for name, write, kind in self.jobs]
        return original(self, quiet=True, workers=1)

    monkeypatch.setattr(_writer.FileJobs, "run", one_thread)
    g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    maps = microtopo.extract(np.c_[g, 0.01 * np.sin(9 * g[:, 0])], resolution=0.1, sigma=0.4)
    write_maps(maps, tmp_path / "m", figure=True)
    assert begun[0] == "overview.png"
    kinds = [name.rsplit(".", 1)[1] for name in begun[1:]]
    assert kinds == sorted(kinds, key=lambda ext: ext == "png")  # every .tif before any .png
    assert {"hillshade.png", "hillshade.tif"} <= set(begun)
