"""Hostile re-run (issue 21): every reproduction of the issue and more, from a shell, as a
new user would type them.

Each case runs ``python -m microtopo ...`` in a scratch folder of its own (the shared
inputs copied in: a ``microtopo synth`` data set, a scan, a maps folder, a block model),
and records:

- the exit status and the wall time (target: the expected status, within 10 s);
- stderr: the number of lines and the last one (every case runs with ``-q``, so a refused
  run must print exactly one line; a Python warning or a traceback is a failure);
- whether every file that was there before is byte-identical afterwards (sha256; links and
  FIFOs compared as what they are, never opened);
- what is left that should not be: after a refusal anything new, after a success anything
  new outside the output, and internal-error logs (``/tmp/microtopo-*.log``).

    python benchmarks/hostile_rerun.py [--scratch /tmp/h21] [--only WORD] [--keep]

Prints one row per case and a summary; exits 1 if any case misses the target. The shared
inputs are built once under SCRATCH/fixtures (about 1 min) and reused by later runs.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": f"{REPO / 'src'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
PY = sys.executable
TARGET_S = 10.0


def microtopo(*args: object) -> list[str]:
    return [PY, "-m", "microtopo", *map(str, args)]


# ---------------------------------------------------------------------------- fixtures


def build_fixtures(fix: Path) -> None:
    """The shared inputs (built once): a data set, its first surface's maps, a block model,
    a 1 M-point scan (for the concurrent runs) and a gzip bomb."""
    fix.mkdir(parents=True, exist_ok=True)
    steps = [
        ("ds", ["synth", fix / "ds", "--surfaces", "2", "--points", "20000"]),
        ("maps", ["extract", fix / "ds" / "surface_00.ply", "-o", fix / "maps", "--npz"]),
        ("model.skops", ["train", fix / "ds", "-o", fix / "model.skops", "--model", "blocks"]),
        ("big", ["synth", fix / "big", "--surfaces", "1", "--points", "600000"]),
    ]
    for name, args in steps:
        if not (fix / name).exists():
            print(f"building fixture {name} ...", flush=True)
            subprocess.run(microtopo(*args, "-q"), env=ENV, check=True)
    bomb = fix / "bomb.xyz.gz"
    if not bomb.exists():  # 2 GB of text in a few MB
        print("building fixture bomb.xyz.gz ...", flush=True)
        block = b"0.125 0.25 0.5\n" * (1 << 16)
        with gzip.open(fix / "bomb.tmp", "wb", compresslevel=6) as fh:
            for _ in range(2 * 1024**3 // len(block)):
                fh.write(block)
        (fix / "bomb.tmp").rename(bomb)


# --------------------------------------------------------------------- snapshots


def tree(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (not following links, never opening FIFOs): its
    relative path and a fingerprint (sha256 of a file, 'dir', the link's target...)."""
    out: dict[str, str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            st = p.lstat()
            if stat.S_ISLNK(st.st_mode):
                out[rel] = "link -> " + os.readlink(p)
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = "dir"
            elif stat.S_ISREG(st.st_mode):
                with open(p, "rb") as fh:
                    out[rel] = hashlib.file_digest(fh, "sha256").hexdigest()
            else:
                out[rel] = f"special {stat.S_IFMT(st.st_mode):o}"
    return out


def logs() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("microtopo-*.log")}


# ------------------------------------------------------------------------- cases


@dataclass
class Case:
    """One hostile run: ``prepare(folder)`` makes its inputs in the case folder and returns
    the command line after ``microtopo`` (run there); ``outputs`` are the paths (relative)
    a successful run may create or replace; ``check(folder, stderr)`` returns further
    problems (a marker file a payload made, a diagnosis that misses the cause...)."""

    name: str
    prepare: Callable[[Path], Sequence[object]]
    expect: int | tuple[int, ...] = 2
    outputs: tuple[str, ...] = ()
    env: dict[str, str] = field(default_factory=dict)
    check: Callable[[Path, str], list[str]] | None = None
    cwd: str = "."
    issue: bool = False  # a reproduction listed in issue 21
    run: Callable[[Case, Path, Sequence[object]], tuple[int, str, float]] | None = None


FIX = Path()  # set in main()


def copy(folder: Path, *names: str) -> Path:
    """The shared inputs ``names`` copied into ``folder``; returns the folder."""
    for name in names:
        src = FIX / name
        if src.is_dir():
            shutil.copytree(src, folder / name, symlinks=True)
        else:
            shutil.copy2(src, folder / name)
    return folder


def touch(path: Path) -> Path:
    path.touch()
    return path


def scan(folder: Path) -> Path:
    """The first surface of the data set, as ``scan.ply`` in ``folder``."""
    shutil.copy2(FIX / "ds" / "surface_00.ply", folder / "scan.ply")
    return folder / "scan.ply"


def write_xyz(path: Path, xyz: np.ndarray) -> Path:
    np.savetxt(path, xyz, fmt="%.17g")
    return path


def grid(n: int = 40, step: float = 0.1) -> np.ndarray:
    """A gently rippled ``n`` × ``n`` grid of points."""
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    x, y = i.ravel() * step, j.ravel() * step
    return np.c_[x, y, 0.01 * np.sin(7 * x) + 0.005 * y]


def says(*words: str) -> Callable[[Path, str], list[str]]:
    """The message must name each of ``words`` (the cause, the fix)."""

    def check(folder: Path, err: str) -> list[str]:
        return [f"message lacks {w!r}" for w in words if w.lower() not in err.lower()]

    return check


def absent(name: str) -> Callable[[Path, str], list[str]]:
    def check(folder: Path, err: str) -> list[str]:
        return [f"{name} exists: the payload ran"] if (folder / name).exists() else []

    return check


def issue_cases() -> list[Case]:
    cases: list[Case] = []

    def add(name: str, prepare: Callable[[Path], Sequence[object]], **kw: object) -> None:
        cases.append(Case(name, prepare, issue=True, **kw))  # type: ignore[arg-type]

    def ds(f: Path) -> Path:
        return copy(f, "ds")

    add(
        "train -o ds/surface_00.ply --overwrite",
        lambda f: (ds(f), ["train", "ds", "-o", "ds/surface_00.ply", "--overwrite"])[1],
    )
    add(
        "features maps -o maps/maps.npz --overwrite",
        lambda f: (copy(f, "maps"), ["features", "maps", "-o", "maps/maps.npz", "--overwrite"])[1],
    )

    def listed_elsewhere(f: Path, links: bool) -> Sequence[object]:
        (f / "other").mkdir()
        info = json.loads((FIX / "ds" / "dataset.json").read_text())
        for name in info["files"]:
            shutil.copy2(FIX / "ds" / name, f / "other" / name)
        (f / "ev").mkdir()
        if links:  # the surfaces are links into other/
            shutil.copy2(FIX / "ds" / "dataset.json", f / "ev" / "dataset.json")
            for name in info["files"]:
                os.symlink(f"../other/{name}", f / "ev" / name)
        else:
            info["files"] = [f"../other/{name}" for name in info["files"]]
            (f / "ev" / "dataset.json").write_text(json.dumps(info))
        return ["evaluate", "ev", "-o", "other", "--overwrite"]

    add(
        "evaluate ev -o other --overwrite (dataset.json lists ../other/*.ply)",
        lambda f: listed_elsewhere(f, False),
    )
    add(
        "evaluate ev -o other --overwrite (the surfaces are links)",
        lambda f: listed_elsewhere(f, True),
    )

    def demo_over(f: Path) -> Sequence[object]:
        (f / "mine").mkdir()
        (f / "mine" / "thesis.tex").write_text("years of work")
        return ["demo", "-o", "mine", "--n-points", "20000"]

    add("demo -o DIR over a folder of other files", demo_over)
    add(
        "two concurrent extract runs to one OUTDIR",
        lambda f: (copy(f, "big"), ["extract"])[1],
        expect=0,
        outputs=("X",),
        run=run_concurrent,
    )

    def fifo(f: Path) -> Sequence[object]:
        os.mkfifo(f / "f.xyz")
        return ["info", "f.xyz"]

    add("info FIFO", fifo)

    def degenerate_obj(f: Path) -> Sequence[object]:
        with open(f / "d.obj", "w") as fh:
            fh.writelines(f"v {x} {y} {z}\n" for x, y, z in grid(30).tolist())
            fh.write("f 1 1 1\n" * 1_000_000)
        return ["extract", "d.obj", "-o", "out"]

    add("extract OBJ of 1e6 faces on one vertex", degenerate_obj, check=says("--mesh-mode"))

    def npy_3n(f: Path) -> Sequence[object]:
        np.save(f / "t.npy", grid(30).T.copy())
        return ["extract", "t.npy", "-o", "out"]

    add("extract (3, N) .npy", npy_3n)
    add(
        "extract --workers 1000",
        lambda f: ["extract", scan(f).name, "-o", "out", "--workers", "1000"],
    )

    def bomb(f: Path, command: str) -> Sequence[object]:
        os.link(FIX / "bomb.xyz.gz", f / "bomb.xyz.gz")  # 2 GB of text: not copied
        return [command, "bomb.xyz.gz"] + (["-o", "out"] if command == "extract" else [])

    for command in ("info", "extract"):
        add(
            f"{command} .xyz.gz -> 2 GB, MICROTOPO_MEMORY_LIMIT=500M",
            partial(bomb, command=command),
            env={"MICROTOPO_MEMORY_LIMIT": "500M"},
            check=says("expands"),
        )
    add(
        "extract --chunk-size 1",
        lambda f: ["extract", scan(f).name, "-o", "out", "--chunk-size", "1"],
    )
    add(
        "extract coordinates of 1e308",
        lambda f: ["extract", write_xyz(f / "h.xyz", grid(20) * 1e307).name, "-o", "out"],
        check=says("overflow"),
    )

    def las_scale(f: Path) -> Sequence[object]:
        sys.path.insert(0, str(REPO / "src"))
        from microtopo import PointCloud
        from microtopo.io import write_points

        path = write_points(f / "s.las", PointCloud(grid(20)))
        data = bytearray(path.read_bytes())
        data[131:155] = np.array([1e300, 1e300, 1e300]).tobytes()  # x, y, z scale factors
        path.write_bytes(bytes(data))
        return ["extract", "s.las", "-o", "out"]

    add("extract LAS with scale 1e300", las_scale)

    def loop_in(f: Path) -> Sequence[object]:
        os.symlink("loop.ply", f / "loop.ply")
        return ["extract", "loop.ply", "-o", "out"]

    def loop_out(f: Path) -> Sequence[object]:
        os.symlink("lo", f / "lo")
        return ["extract", scan(f).name, "-o", "lo"]

    add("extract a symlink loop as input", loop_in)
    add("extract a symlink loop as output", loop_out)
    add(
        "extract -o NAME longer than the file system allows",
        lambda f: ["extract", scan(f).name, "-o", "x" * 300],
    )
    add(
        "extract --scheduler tcp://127.0.0.1:1",
        lambda f: ["extract", scan(f).name, "-o", "out", "--scheduler", "tcp://127.0.0.1:1"],
    )

    def corrupt_npz(f: Path) -> Sequence[object]:
        copy(f, "maps")
        (f / "maps" / "maps.npz").write_bytes(b"PK\x03\x04 this is not a zip")
        return ["features", "maps", "-o", "f.npz"]

    add("features a corrupt maps.npz", corrupt_npz)

    def no_params(f: Path) -> Sequence[object]:
        import skops.io as sio

        sio.dump(
            {"format": "microtopo-model", "format_version": 2, "estimator": None}, f / "m.skops"
        )
        return ["classify", "m.skops", scan(f).name, "-o", "out"]

    add("classify a model dict without params", no_params)
    add(
        "features --group 1e20",
        lambda f: ["features", scan(f).name, "-o", "f.npz", "--group", "1e20"],
    )
    add("synth --spacing 1e-300", lambda f: ["synth", "s", "--spacing", "1e-300"])
    add(
        "extract a grid offset by 1e15",
        lambda f: ["extract", write_xyz(f / "o.xyz", grid(12) + 1e15).name, "-o", "out"],
        check=says("offset"),
    )

    def outlier(f: Path) -> Sequence[object]:
        xyz = grid(40)
        xyz[0, 2] = 1e5
        return ["extract", write_xyz(f / "o.xyz", xyz).name, "-o", "out"]

    add(
        "extract one z outlier (diagnosis: --plane-method robust)",
        outlier,
        check=says("--plane-method robust"),
    )
    add(
        "extract --up 1e308,1e308,1e308",
        lambda f: ["extract", scan(f).name, "-o", "out", "--up", "1e308,1e308,1e308"],
    )
    add('extract -o ""', lambda f: ["extract", scan(f).name, "-o", ""])

    def dangling(f: Path) -> Sequence[object]:
        os.symlink("nowhere/maps", f / "dl")
        return ["extract", scan(f).name, "-o", "dl"]

    add("extract -o a dangling symlink", dangling)

    def pickle_payload(f: Path) -> Sequence[object]:
        import pickle

        class Payload:
            def __reduce__(self) -> tuple[object, ...]:
                return (os.system, (f"touch {f / 'PWNED'}",))

        (f / "m.joblib").write_bytes(
            pickle.dumps({"format": "microtopo-model", "estimator": Payload()})
        )
        return ["classify", "m.joblib", scan(f).name, "-o", "out"]

    add(
        "classify a pickle model with a code payload",
        pickle_payload,
        check=lambda f, e: absent("PWNED")(f, e) + says("--trust")(f, e),
    )

    def skops_payload(f: Path, module: str, func: str) -> Sequence[object]:
        import zipfile

        code = f"open({str(f / 'PWNED')!r}, 'w').close()"
        schema = json.loads(zipfile.ZipFile(FIX / "model.skops").read("schema.json"))
        args = [code] if module == "builtins" else [code, {}]
        schema["content"]["estimator"] = skops_call(module, func, args)
        with zipfile.ZipFile(FIX / "model.skops") as src, zipfile.ZipFile(f / "m.skops", "w") as z:
            for name in src.namelist():
                z.writestr(name, json.dumps(schema) if name == "schema.json" else src.read(name))
        return ["classify", "m.skops", scan(f).name, "-o", "out"]

    add(
        "classify a skops model calling builtins.exec",
        lambda f: skops_payload(f, "builtins", "exec"),
        check=absent("PWNED"),
    )
    return cases


def skops_call(module: str, func: str, args: Sequence[object]) -> dict[str, object]:
    """A skops node that calls ``module.func(*args)`` when loaded (ConstructorFromReduceNode)."""

    def node(value: object) -> dict[str, object]:
        if isinstance(value, dict):
            return {
                "__class__": "dict",
                "__module__": "builtins",
                "__loader__": "DictNode",
                "content": {},
                "key_types": {
                    "__class__": "list",
                    "__module__": "builtins",
                    "__loader__": "ListNode",
                    "content": [],
                },
            }
        return {
            "__class__": "str",
            "__module__": "builtins",
            "__loader__": "JsonNode",
            "content": json.dumps(value),
            "is_json": True,
        }

    return {
        "__class__": func,
        "__module__": module,
        "__loader__": "ConstructorFromReduceNode",
        "content": {
            "__class__": "tuple",
            "__module__": "builtins",
            "__loader__": "TupleNode",
            "content": [node(a) for a in args],
        },
    }


# ------------------------------------------------------------------ special runs


def run_concurrent(case: Case, folder: Path, argv: Sequence[object]) -> tuple[int, str, float]:
    """Two runs writing one new output, started together on the 600 k-point scan with
    another option each (``extract`` to one OUTDIR, ``features`` to one file; no
    --overwrite): one must exit 0, the other 2, and the output be complete and the
    winner's."""
    command = str(argv[0])
    t0 = time.perf_counter()
    big = folder / "big" / "surface_00.ply"
    out, option, values = ("X", "--sigma", ("0.7", "1.5"))
    if command == "features":
        out, option, values = ("f.npz", "--block", ("2", "3"))
    procs = {
        v: subprocess.Popen(
            microtopo(command, big, "-o", out, option, v, "-q"),
            cwd=folder,
            env=ENV,
            stderr=subprocess.PIPE,
            text=True,
        )
        for v in values
    }
    got = {v: (p.wait(timeout=300), p.stderr.read() if p.stderr else "") for v, p in procs.items()}
    wall = time.perf_counter() - t0
    codes = sorted(c for c, _ in got.values())
    problems = [] if codes == [0, 2] else [f"exits {codes}"]
    winner = [v for v, (c, _) in got.items() if c == 0]
    try:
        if command == "features":
            with np.load(folder / out) as z:
                held = json.loads(str(z["metadata"]))["block"]
        else:
            held = json.loads((folder / out / "metadata.json").read_text())["sigma"]
            expected = {"depth.tif", "topography.tif", "valleys.tif", "peaks.tif"}
            if not expected <= {p.name for p in (folder / out).iterdir()}:
                problems.append(f"{out} incomplete")
        if not winner or abs(float(held) - float(winner[0])) > 1e-9:
            problems.append(f"{out} holds {option} {held}, the winner ran {winner}")
    except (OSError, ValueError, KeyError) as exc:
        problems.append(f"{out} unreadable: {exc}")
    err = " | ".join(e.strip() for _, e in got.values() if e.strip())
    return (
        (0 if not problems else 99),
        err + ("" if not problems else " PROBLEMS: " + "; ".join(problems)),
        wall,
    )


# ------------------------------------------------------------------------- runner


@dataclass
class Row:
    case: Case
    code: int
    seconds: float
    lines: int
    last: str
    intact: bool
    left: list[str]
    problems: list[str]

    @property
    def ok(self) -> bool:
        return not self.problems


def run_case(case: Case, folder: Path) -> Row:
    argv = case.prepare(folder)
    before = tree(folder)
    logs_before = logs()
    if case.run is not None:
        code, err, wall = case.run(case, folder, argv)
    else:
        t0 = time.perf_counter()
        proc = subprocess.run(
            microtopo(*argv, "-q"),
            cwd=folder / case.cwd,
            env={**ENV, **case.env},
            capture_output=True,
            text=True,
            timeout=300,
            stdin=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - t0
        code, err = proc.returncode, proc.stderr
    after = tree(folder)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    changed = [
        k for k, v in before.items() if after.get(k) != v and not _under(k, case.outputs, code)
    ]
    new = [k for k in after if k not in before and not _under(k, case.outputs, code)]
    new += [f"/tmp/{n}" for n in logs() - logs_before]
    expect = case.expect if isinstance(case.expect, tuple) else (case.expect,)
    problems = []
    if code not in expect:
        problems.append(f"exit {code}, expected {'/'.join(map(str, expect))}")
    if code != 0 and case.run is None and len(lines) != 1:
        problems.append(f"{len(lines)} lines")
    if "Traceback" in err or "Warning:" in err:
        problems.append("traceback or warning on the terminal")
    if changed:
        problems.append("inputs changed: " + ", ".join(changed[:3]))
    if new:
        problems.append("left: " + ", ".join(new[:3]))
    if wall > TARGET_S:
        problems.append(f"{wall:.1f} s")
    if case.check is not None and case.run is None:
        problems += case.check(folder, err)
    return Row(case, code, wall, len(lines), lines[-1] if lines else "", not changed, new, problems)


def _under(rel: str, outputs: tuple[str, ...], code: int) -> bool:
    """``rel`` is (inside) an output a successful run may write."""
    return code == 0 and any(rel == o or rel.startswith(o.rstrip("/") + "/") for o in outputs)


def main() -> int:
    global FIX
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scratch", type=Path, default=Path(tempfile.gettempdir()) / "h21")
    parser.add_argument("--only", help="run only the cases whose name holds this word")
    parser.add_argument("--keep", action="store_true", help="keep the case folders")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = parser.parse_args()
    FIX = args.scratch / "fixtures"
    build_fixtures(FIX)
    cases = issue_cases() + hostile_cases()
    if args.only:
        cases = [c for c in cases if args.only.lower() in c.name.lower()]
    runs = args.scratch / "cases"
    shutil.rmtree(runs, ignore_errors=True)
    rows = []
    for i, case in enumerate(cases):
        folder = runs / f"{i:03d}"
        folder.mkdir(parents=True)
        row = run_case(case, folder)
        rows.append(row)
        mark = "ok  " if row.ok else "FAIL"
        print(
            f"{mark} {row.code:>3} {row.seconds:5.1f}s {'intact' if row.intact else 'CHANGED':7} "
            f"{'-' if not row.left else 'LEFT'} {'I' if case.issue else 'N'} {case.name}"
            + ("" if row.ok else f"  [{'; '.join(row.problems)}]"),
            flush=True,
        )
        if row.last:
            print(f"       {row.last[:200]}", flush=True)
        while MOUNTS:
            subprocess.run(["umount", MOUNTS.pop()], check=False)
        if not args.keep:
            _remove(folder)
    if args.markdown:
        print("\n| case | exit | s | inputs intact | leftovers | ok |\n|---|---|---|---|---|---|")
        for r in rows:
            verdict = "yes" if r.ok else "NO: " + "; ".join(r.problems)
            print(
                f"| {r.case.name} | {r.code} | {r.seconds:.1f} | {'yes' if r.intact else 'NO'} | "
                f"{', '.join(r.left) or 'none'} | {verdict} |"
            )
    failed = [r for r in rows if not r.ok]
    print(
        f"\n{len(rows) - len(failed)} of {len(rows)} cases meet the target; "
        f"slowest {max((r.seconds for r in rows), default=0):.1f} s"
    )
    return 1 if failed else 0


def _remove(folder: Path) -> None:
    for dirpath, dirnames, _ in os.walk(folder):  # read-only folders a case made
        for d in dirnames:
            p = Path(dirpath) / d
            if not p.is_symlink():
                p.chmod(0o755)
    shutil.rmtree(folder, ignore_errors=True)


def hostile_cases() -> list[Case]:
    """Variations in the same spirit, not in docs/reliability.md before this re-run."""
    cases: list[Case] = []

    def add(name: str, prepare: Callable[[Path], Sequence[object]], **kw: object) -> None:
        cases.append(Case(name, prepare, **kw))  # type: ignore[arg-type]

    def ds_link(f: Path) -> Path:
        os.symlink("ds", copy(f, "ds") / "dl")
        return f

    add(
        "train ds -o dl/surface_00.ply --overwrite (dl -> ds)",
        lambda f: (ds_link(f), ["train", "ds", "-o", "dl/surface_00.ply", "--overwrite"])[1],
    )
    add(
        "evaluate ds -o dl --overwrite (dl -> ds)",
        lambda f: (ds_link(f), ["evaluate", "ds", "-o", "dl", "--overwrite"])[1],
    )
    add(
        "extract surface_00.ply -o . --overwrite, inside the input's folder",
        lambda f: (copy(f, "ds"), ["extract", "surface_00.ply", "-o", ".", "--overwrite"])[1],
        cwd="ds",
    )
    add(
        "extract ds/surface_00.ply -o ds/.. --overwrite",
        lambda f: (copy(f, "ds"), ["extract", "ds/surface_00.ply", "-o", "ds/..", "--overwrite"])[
            1
        ],
    )
    add(
        "classify model.skops model.skops (the model as the scan)",
        lambda f: (copy(f, "model.skops"), ["classify", "model.skops", "model.skops", "-o", "out"])[
            1
        ],
    )
    add(
        "train ds --surfaces 0 0 (a surface given twice)",
        lambda f: (
            copy(f, "ds"),
            ["train", "ds", "--model", "blocks", "--surfaces", "0", "0", "-o", "m.skops"],
        )[1],
    )
    add(
        "classify -o model.skops --overwrite (the output is the model)",
        lambda f: (
            copy(f, "model.skops"),
            ["classify", "model.skops", scan(f).name, "-o", "model.skops", "--overwrite"],
        )[1],
    )
    add(
        "train ds -o ds --overwrite",
        lambda f: (copy(f, "ds"), ["train", "ds", "-o", "ds", "--overwrite"])[1],
    )
    add(
        "features maps -o maps/f.npz (inside the maps folder)",
        lambda f: (copy(f, "maps"), ["features", "maps", "-o", "maps/f.npz"])[1],
    )

    # Hard links: outputs are renamed into place, never written through, so the input's
    # other name keeps its bytes (a correct result).
    def hard_link(f: Path) -> Sequence[object]:
        os.link(scan(f), f / "hl.npz")
        return ["features", "scan.ply", "-o", "hl.npz", "--overwrite"]

    add(
        "features scan.ply -o hl.npz --overwrite (hl.npz: a hard link of the input)",
        hard_link,
        expect=0,
        outputs=("hl.npz",),
    )

    def hard_linked_folder(f: Path) -> Sequence[object]:
        copy(f, "ds")
        os.link(f / "ds" / "surface_00.ply", f / "hl.ply")
        return ["extract", "hl.ply", "-o", "ds", "--overwrite"]

    add(
        "extract hl.ply -o ds --overwrite (ds holds the input's other name)",
        hard_linked_folder,
        expect=0,
        outputs=("ds",),
    )

    def read_only(f: Path) -> Sequence[object]:
        (f / "ro").mkdir()
        (f / "ro").chmod(0o555)
        return ["extract", scan(f).name, "-o", "ro/out"]

    root = os.geteuid() == 0
    add(
        "extract -o ro/out (a read-only parent" + (", as root)" if root else ")"),
        read_only,
        expect=0 if root else 2,
        outputs=("ro/out",),
    )
    add(
        "extract unicode and spaces in both paths",
        lambda f: (
            scan(f).rename(f / "é scan 🙂.ply"),
            ["extract", "é scan 🙂.ply", "-o", "sortie é 🙂"],
        )[1],
        expect=0,
        outputs=("sortie é 🙂",),
    )
    add(
        "extract a newline in both names",
        lambda f: (scan(f).rename(f / "a\nb.ply"), ["extract", "a\nb.ply", "-o", "o\nut"])[1],
        expect=0,
        outputs=("o\nut",),
    )
    add(
        "extract --resolution 50 (a 1 x 1 grid)",
        lambda f: ["extract", scan(f).name, "-o", "out", "--resolution", "50"],
    )
    add("extract --sigma 0", lambda f: ["extract", scan(f).name, "-o", "out", "--sigma", "0"])
    nan_options = [
        ("extract", "--sigma"),
        ("extract", "--resolution"),
        ("extract", "--window"),
        ("extract", "--cutoff"),
        ("extract", "--up"),
        ("extract", "--chunk-size"),
        ("extract", "--tile-size"),
        ("features", "--block"),
        ("features", "--stride"),
        ("features", "--min-valid"),
        ("features", "--value-range"),
        ("classify", "--threshold"),
        ("classify", "--stride"),
        ("synth", "--difficulty"),
        ("synth", "--label-fraction"),
        ("synth", "--spacing"),
        ("train", "--learning-rate"),
        ("train", "--block"),
        ("evaluate", "--buffer"),
        ("evaluate", "--tile"),
        ("demo", "--sigma"),
    ]
    for command, option in nan_options:
        add(f"{command} {option} nan", partial(nan_argv, command=command, option=option))
    for ext in (
        "ply",
        "xyz",
        "csv",
        "txt",
        "xyz.gz",
        "npy",
        "npz",
        "las",
        "laz",
        "pcd",
        "obj",
        "stl",
        "e57",
        "tif",
        "x3p",
    ):
        text = ext in ("xyz", "csv", "txt", "xyz.gz")  # an empty cloud (0 points) by design
        add(
            f"info a zero-byte .{ext}" + (" (0 points)" if text else ""),
            partial(empty_file, ext=ext, command="info"),
            expect=0 if text else 2,
        )
    for ext in ("ply", "xyz"):
        add(
            f"extract a zero-byte .{ext}",
            partial(empty_file, ext=ext, command="extract"),
        )
    add(
        "info a one-line text file named .sur (read as an ASC map without pixel size)",
        lambda f: ((f / "t.sur").write_text("x\n"), ["info", "t.sur"])[1],
    )
    add(
        "Ctrl-C while writing, --overwrite over previous outputs",
        previous_outputs,
        expect=130,
        run=run_interrupted,
    )

    def fifo_out(f: Path) -> Sequence[object]:
        os.mkfifo(f / "f.npz")
        return ["features", scan(f).name, "-o", "f.npz", "--overwrite"]

    add("features -o a FIFO --overwrite", fifo_out)
    if root:

        def device_out(f: Path) -> Sequence[object]:
            os.mknod(f / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
            return ["features", scan(f).name, "-o", "null", "--overwrite"]

        add(
            "features -o a character device (as /dev/null) --overwrite: writes null.npz",
            device_out,
            expect=0,
            outputs=("null.npz",),
        )

        def device_model(f: Path) -> Sequence[object]:
            copy(f, "ds")
            os.mknod(f / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
            return ["train", "ds", "-o", "null", "--overwrite"]

        add("train -o a character device (as /dev/null) --overwrite", device_model)

    def precious(f: Path) -> Sequence[object]:
        (f / "precious").mkdir()
        (f / "precious" / "thesis.tex").write_text("years of work")
        os.symlink("precious", f / "out")
        return ["extract", scan(f).name, "-o", "out", "--overwrite"]

    add(
        "extract -o LINK --overwrite, the link to a folder of other files",
        precious,
        expect=0,
        outputs=("out",),
    )

    def fifo_member(f: Path) -> Sequence[object]:
        copy(f, "ds")
        (f / "ds" / "surface_01.ply").unlink()
        os.mkfifo(f / "ds" / "surface_01.ply")
        return ["train", "ds", "-o", "m.skops"]

    add("train ds whose second surface is a FIFO", fifo_member)
    add("extract a folder as input", lambda f: (copy(f, "ds"), ["extract", "ds", "-o", "out"])[1])
    add("info a folder", lambda f: (copy(f, "ds"), ["info", "ds"])[1])
    add(
        "extract with MICROTOPO_MEMORY_LIMIT=banana",
        lambda f: ["extract", scan(f).name, "-o", "out"],
        env={"MICROTOPO_MEMORY_LIMIT": "banana"},
    )

    def link_to_fifo(f: Path) -> Sequence[object]:
        os.mkfifo(f / "f.xyz")
        os.symlink("f.xyz", f / "l.xyz")
        return ["info", "l.xyz"]

    add("info a link to a FIFO", link_to_fifo)
    add("info /dev/stdin (stdin: /dev/null)", lambda f: ["info", "/dev/stdin"])
    add("extract -o /proc/out", lambda f: ["extract", scan(f).name, "-o", "/proc/out"])
    add(
        "extract -o scan.ply/out (the parent is a file)",
        lambda f: ["extract", scan(f).name, "-o", "scan.ply/out"],
    )

    def runstring(f: Path) -> Sequence[object]:
        import zipfile

        code = f"open({str(f / 'PWNED')!r}, 'w').close()"
        schema = json.loads(zipfile.ZipFile(FIX / "model.skops").read("schema.json"))
        schema["content"]["estimator"] = skops_call(
            "numpy.testing._private.utils", "runstring", [code, {}]
        )
        with zipfile.ZipFile(FIX / "model.skops") as src, zipfile.ZipFile(f / "m.skops", "w") as z:
            for name in src.namelist():
                z.writestr(name, json.dumps(schema) if name == "schema.json" else src.read(name))
        return ["classify", "m.skops", scan(f).name, "-o", "out"]

    add(
        "classify a skops model calling numpy.testing's runstring (exec)",
        runstring,
        check=absent("PWNED"),
    )

    def hidden_bomb(f: Path) -> Sequence[object]:
        shutil.copy2(FIX / "bomb.xyz.gz", f / "b.xyz.gz")
        with open(f / "b.xyz.gz", "ab") as fh:  # the trailer now tells 6 bytes
            fh.write(gzip.compress(b"1 2 3\n"))
        return ["info", "b.xyz.gz"]

    add(
        "info .xyz.gz -> 2 GB behind a small last member, MICROTOPO_MEMORY_LIMIT=500M",
        hidden_bomb,
        env={"MICROTOPO_MEMORY_LIMIT": "500M"},
        check=says("expands"),
    )

    def previous_output_cwd(f: Path) -> Sequence[object]:
        scan(f)
        (f / "out").mkdir()
        (f / "out" / "old.txt").write_text("a previous run")
        return ["extract", "../scan.ply", "-o", ".", "--overwrite"]

    add(
        "extract ../scan.ply -o . --overwrite from inside a previous output",
        previous_output_cwd,
        cwd="out",
        expect=0,
        outputs=("out",),
    )
    add(
        "two concurrent features runs to one new file",
        lambda f: (copy(f, "big"), ["features"])[1],
        expect=0,
        outputs=("f.npz",),
        run=run_concurrent,
    )
    add(
        "extract -o a path beyond PATH_MAX",
        lambda f: ["extract", scan(f).name, "-o", "/".join(["d" * 200] * 22) + "/out"],
    )
    add(
        "extract -s.ply (a name starting with a dash)",
        lambda f: ["extract", "-s.ply", "-o", "o"],
    )
    if _can_mount():
        add("extract to a full file system (a 300 KB tmpfs)", full_disk, outputs=())
        add(
            "extract --overwrite on a nearly full file system: previous outputs kept",
            partial(full_disk, size="700k", previous=True),
        )
    return cases


def empty_file(f: Path, ext: str, command: str) -> Sequence[object]:
    touch(f / f"empty.{ext}")
    return [command, f"empty.{ext}"] + (["-o", "out"] if command == "extract" else [])


def nan_argv(f: Path, command: str, option: str) -> Sequence[object]:
    value = "nan,0,1" if option == "--up" else "nan,1" if option == "--value-range" else "nan"
    if command in ("extract", "features"):
        return [
            command,
            scan(f).name,
            "-o",
            "out.npz" if command == "features" else "out",
            option,
            value,
        ]
    if command == "classify":
        copy(f, "model.skops")
        return [command, "model.skops", scan(f).name, "-o", "out", option, value]
    if command in ("train", "evaluate"):
        copy(f, "ds")
        return [command, "ds", "-o", "out", option, value]
    if command == "synth":
        return [command, "out", option, value]
    return [command, "-o", "out", option, value]


def _can_mount() -> bool:
    if os.geteuid() != 0 or not shutil.which("mount"):
        return False
    probe = Path(tempfile.mkdtemp())
    try:
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", probe], capture_output=True
        )
        if done.returncode == 0:
            subprocess.run(["umount", probe], check=True)
        return done.returncode == 0
    finally:
        probe.rmdir()


def full_disk(f: Path, size: str = "300k", previous: bool = False) -> Sequence[object]:
    """A real full disk: a tmpfs of ``size`` (unmounted after the case, see main); with
    ``previous``, the outputs of a first run there, to be replaced with --overwrite by a
    run that needs more room than is left."""
    scan(f)
    (f / "tiny").mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", f / "tiny"], check=True)
    MOUNTS.append(f / "tiny")
    argv: list[object] = ["extract", "scan.ply", "-o", "tiny/out"]
    if not previous:
        return argv
    subprocess.run(microtopo(*argv, "-q"), cwd=f, env=ENV, check=True)
    return [*argv, "--overwrite", "--npz", "--points", "--sigma", "1"]


MOUNTS: list[Path] = []


def previous_outputs(folder: Path) -> Sequence[object]:
    copy(folder, "big")
    big = folder / "big" / "surface_00.ply"
    subprocess.run(microtopo("extract", big, "-o", "X", "-q"), cwd=folder, env=ENV, check=True)
    return []


def run_interrupted(case: Case, folder: Path, argv: Sequence[object]) -> tuple[int, str, float]:
    """SIGINT once the new outputs are being written (a file in the partial folder) of an
    extraction with --overwrite over previous outputs: exit 130, the previous outputs
    byte-identical, nothing else left."""
    big = folder / "big" / "surface_00.ply"
    before = tree(folder)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        microtopo("extract", big, "-o", "X", "--overwrite", "--sigma", "1.5", "-q"),
        cwd=folder,
        env=ENV,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        partial = [p for p in folder.iterdir() if ".X.partial-" in p.name]
        if partial and any(partial[0].iterdir()):
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.005)
    err = proc.communicate(timeout=60)[1]
    wall = time.perf_counter() - t0
    problems = []
    if tree(folder) != before:
        problems.append("X is not the previous output, or something was left")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if len(lines) != 1:
        problems.append(f"{len(lines)} lines")
    return (
        proc.returncode if not problems else 99,
        err.strip() + ("" if not problems else " PROBLEMS: " + "; ".join(problems)),
        wall,
    )


if __name__ == "__main__":
    sys.exit(main())
