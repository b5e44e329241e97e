"""The evaluation report: CSV tables, a Markdown summary, the box plot, timings.

``write_report(evaluation, REPORT)`` writes, atomically (a temporary folder renamed into
place; an existing non-empty ``REPORT`` is replaced only with ``overwrite``):

``results.csv``
    One row per method and fold (``split`` = ``cv``, ``fold`` = 0..n-1) and one per
    method on the test surfaces (``split`` = ``test``, ``fold`` = ``test``): f1,
    precision and recall of the minority (engraved) class, precision, recall and f1 of
    the majority class, accuracy, balanced accuracy, block counts, fitted estimators
    (``n_estimators``; ``n_resets`` for microtopo's RUSBoost), fit and predict seconds.
``summary.csv`` / ``summary.md``
    Per method: mean and standard deviation (ddof = 1) over the folds of f1, precision and
    recall (both classes), the test-surface scores, the fitted estimators; the best method
    (highest mean cross-validated f1) marked; the paper's findings checked; the
    representations ranked; both significance tests of the best method against every
    other; timings.
``significance.csv``
    The best method against every other: mean f1 of both, their difference, Fisher's
    randomisation test p (exact or not, assignments), Student's paired t and p,
    significance of each at alpha = 0.05.
``boxplot.png``
    The paper's Fig. 3: one box of fold f1 scores per method, grouped by representation,
    with the test-surface f1 as a cross; the best method's box is drawn bold.
``folds.csv``
    The training blocks: surface, block origin (row, col), centre (u, v), label, spatial
    tile and the fold each is tested in.
``timings.json``, ``evaluation.json``
    Seconds per stage and microseconds per point of the extraction and of every feature
    (dense 3D descriptors included); the configuration, the folds and the paper check
    (JSON).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._atomic import atomic_output_dir

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .evaluate import Evaluation

log = logging.getLogger("microtopo")

__all__ = ["REPORT_FILES", "RESULT_COLUMNS", "boxplot_figure", "write_report"]

#: The files of a report.
REPORT_FILES = (
    "results.csv",
    "summary.csv",
    "summary.md",
    "significance.csv",
    "boxplot.png",
    "folds.csv",
    "timings.json",
    "evaluation.json",
)
#: Columns of ``results.csv``.
RESULT_COLUMNS = (
    "method", "representation", "feature", "split", "fold",
    "f1", "precision", "recall", "precision_majority", "recall_majority", "f1_majority",
    "accuracy", "balanced_accuracy",
    "pixel_roc_auc", "pixel_average_precision", "pixel_f1", "pixel_iou", "pixel_precision",
    "pixel_recall",
    "n_test", "n_positive", "n_predicted_positive", "n_train", "n_train_positive",
    "n_estimators", "n_resets", "fit_s", "predict_s",
)  # fmt: skip
#: Colours of the representations in the box plot.
_COLOURS = {
    "color": "#e6ab02",
    "depth": "#7570b3",
    "dgm": "#1b9e77",
    "etm": "#d95f02",
    "etm_valleys": "#e7298a",
    "etm_peaks": "#a6761d",
    "topography": "#66a61e",
    "3d": "#666666",
    "dense": "#2166ac",
}


_STAR = "**\\***"


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, float | np.floating):
        return "nan" if math.isnan(v) else repr(float(v))
    return str(v)


def _csv(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def _pm(mean: float, sd: float) -> str:
    return f"{mean:.3f} ± {sd:.3f}"


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def boxplot_figure(evaluation: Evaluation, *, metric: str = "f1", dpi: int = 120) -> Figure:
    """The paper's Fig. 3: fold scores per method, grouped by representation.

    Returns a matplotlib ``Figure`` (not attached to pyplot); save it with
    ``fig.savefig(path)``.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    groups: dict[str, list[Any]] = {}
    for m in evaluation.methods:
        groups.setdefault(m.representation, []).append(m)
    best = evaluation.best.name
    data, pos, colours, ticks, tests, bold = [], [], [], [], [], []
    centres: list[tuple[float, str]] = []
    x = 0.0
    for rep, ms in groups.items():
        start = x
        for m in ms:
            data.append(evaluation.fold_scores(m, metric))
            pos.append(x)
            colours.append(_COLOURS.get(rep.split("+")[0], "#999999"))
            ticks.append(m.feature.upper() + (" *" if m.name == best else ""))
            tests.append(evaluation.test_score(m, metric))
            bold.append(m.name == best)
            x += 1.0
        centres.append(((start + x - 1.0) / 2.0, rep.upper()))
        x += 0.8
    width = max(7.0, 0.55 * len(data) + 2.5)
    fig = Figure(figsize=(width, 5.2), dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    parts = ax.boxplot(data, positions=pos, widths=0.6, patch_artist=True, showmeans=False)
    for patch, colour, b in zip(parts["boxes"], colours, bold, strict=True):
        patch.set_facecolor(colour)
        patch.set_alpha(0.75)
        patch.set_linewidth(2.4 if b else 1.0)
    for med in parts["medians"]:
        med.set_color("black")
    ax.scatter(pos, tests, marker="x", color="#b2182b", zorder=3, label="test surface(s)")
    ax.set_xticks(pos, ticks, rotation=60, ha="right", fontsize=8)
    ax.set_xlim(min(pos) - 0.8, max(pos) + 0.8)
    lo = min(float(np.min(d)) for d in data)
    lo = min(lo, float(np.min(tests)))
    ax.set_ylim(
        max(0.0, lo - 0.08),
        min(1.0, max(max(float(np.max(d)) for d in data), float(np.max(tests))) + 0.08),
    )
    for cx, name in centres:
        ax.text(
            cx,
            1.01,
            name,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=9,
            fontweight="bold",
        )
    seps = [p - 0.9 for p, prev in zip(pos[1:], pos[:-1], strict=True) if p - prev > 1.5]
    for s in seps:
        ax.axvline(s, color="0.8", lw=0.8)
    ax.set_ylabel(f"{metric} of the engraved class")
    ax.grid(axis="y", color="0.9")
    handles = [
        Patch(facecolor=_COLOURS.get(r.split("+")[0], "#999999"), alpha=0.75, label=r)
        for r in groups
    ]
    handles.append(ax.collections[0])  # type: ignore[arg-type]
    ax.legend(handles=handles, fontsize=7, loc="lower right", ncols=2)
    n = evaluation.folds.n_folds
    fig.suptitle(
        f"{metric} over {n} spatially grouped folds (boxes) and on the test surface(s) (x); "
        f"* best mean",
        fontsize=10,
    )
    return fig


def _summary_md(
    ev: Evaluation,
    summary: list[dict[str, Any]],
    sig: list[dict[str, Any]],
    check: dict[str, Any],
    pixel_sig: Sequence[dict[str, Any]] = (),
) -> str:
    c = ev.config
    ext = c["extraction"]
    unit = ext.get("units") or "units"
    folds = c["folds"]
    dense = c.get("dense") or {}
    per_split = "; ".join(
        ",".join(f"{v:g}" for v in sp) for sp in dense.get("scales_px_per_split", [])
    )
    lines = [
        "# microtopo evaluation",
        "",
        f"- Data set: `{c['dataset']}` -- {len(c['surfaces'])} surfaces; training: "
        f"{', '.join(c['train_surfaces'])}; test: {', '.join(c['test_surfaces'])}.",
        f"- Blocks: {c['n_blocks']} ({c['n_blocks_train']} training, {c['n_blocks_test']} "
        f"test), side {c['block_px']} px; class {c['positive_class']} (minority) "
        f"{100 * c['positive_fraction_train']:.1f} % of training, "
        f"{100 * c['positive_fraction_test']:.1f} % of test blocks.",
        f"- Extraction: resolution {ext['resolution']:.5g} {unit} ({ext['resolution_source']}), "
        f"sigma {ext['sigma']:.4g} {unit} (W = {ext['window_px']:.3g} px).",
        f"- Classifier: `{c['classifier_description']['class']}` "
        f"{json.dumps(c['classifier_description']['params'], sort_keys=True)}"
        + (" (block methods)." if dense else "."),
        *(
            [
                f"- Dense method: pixels {dense.get('pixels')} per class and training "
                f"surface, scales {dense.get('scales')} (px per split: {per_split}), colour "
                f"{dense.get('colour')}, context stage {dense.get('context')}; "
                "fitted on the pixels of each split's training blocks."
            ]
            if dense
            else []
        ),
        f"- Cross-validation: {folds['n_folds']} spatial folds over {folds['n_tiles']} tiles of "
        f"{folds['tile']:.4g} {unit}, buffer {folds['buffer']:.4g} {unit} (training blocks "
        f"dropped per fold: {min(folds['n_dropped_by_buffer'])}-"
        f"{max(folds['n_dropped_by_buffer'])}); seed {c['seed']}.",
        "",
        "## Results",
        "",
        "Mean ± sd over the folds; precision and recall of the engraved (minority) class, then "
        "of the natural class; f1 of the engraved class. **\\*** = best mean f1. Estimators: "
        "ensemble members fitted (min-max over the folds; on the test fit).",
        "",
        "| | method | f1 | precision | recall | precision (nat.) | recall (nat.) | test f1 "
        "| estimators |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        est = (
            "-"
            if r["n_estimators_min"] is None
            else f"{r['n_estimators_min']}-{r['n_estimators_max']} ({r['test_n_estimators']})"
        )
        lines.append(
            f"| {_STAR if r['best'] else ''} | `{r['method']}` "
            f"| {_pm(r['f1_mean'], r['f1_sd'])} "
            f"| {_pm(r['precision_mean'], r['precision_sd'])} "
            f"| {_pm(r['recall_mean'], r['recall_sd'])} "
            f"| {_pm(r['precision_majority_mean'], r['precision_majority_sd'])} "
            f"| {_pm(r['recall_majority_mean'], r['recall_majority_sd'])} "
            f"| {r['test_f1']:.3f} | {est} |"
        )
    lines += [
        "",
        "At pixel resolution (each block's probability painted on its labelled pixels, the "
        "dense method's own probability of every such pixel, against the pixel labels; "
        "engraved class; mean ± sd over the folds, then the test surfaces):",
        "",
        "| method | pixel ROC AUC | pixel AP | pixel f1 | pixel IoU | test AUC | test f1 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        lines.append(
            f"| `{r['method']}` "
            f"| {_pm(r['pixel_roc_auc_mean'], r['pixel_roc_auc_sd'])} "
            f"| {_pm(r['pixel_average_precision_mean'], r['pixel_average_precision_sd'])} "
            f"| {_pm(r['pixel_f1_mean'], r['pixel_f1_sd'])} "
            f"| {_pm(r['pixel_iou_mean'], r['pixel_iou_sd'])} "
            f"| {r['test_pixel_roc_auc']:.3f} | {r['test_pixel_f1']:.3f} |"
        )
    lines += ["", "## The paper's findings, checked", ""]
    if "proposal_is_best" in check:
        lines.append(
            f"- ETM with GHS+SF (`{check['proposal']}`) is the best block method: "
            f"**{'yes' if check['proposal_is_best'] else 'no'}** (best: `{check['best']}`; "
            f"ETM GHS+SF f1 {check['proposal_f1_mean']:.3f}, test {check['proposal_test_f1']:.3f})."
        )
        for key, better, what in (
            ("best_baseline", "proposal_significantly_better", "the best baseline"),
            (
                "best_dense3d",
                "proposal_significantly_better_than_dense3d",
                "the best dense 3D descriptor",
            ),
        ):
            if key not in check:
                continue
            cmp = check[f"proposal_vs_{key}"]
            verdict = "significantly better" if check[better] else "not significantly better"
            lines.append(
                f"- Against {what} `{check[key]}` "
                f"(f1 {check[f'{key}_f1_mean']:.3f}, test "
                f"{check[f'{key}_test_f1']:.3f}): difference "
                f"{cmp['mean_difference']:+.3f}; randomisation p = {_p(cmp['randomization_p'])}"
                f" ({'exact' if cmp['randomization_exact'] else 'sampled'}, "
                f"{cmp['randomization_resamples']} assignments), paired t = "
                f"{cmp['t_statistic']:.3g}, p = {_p(cmp['t_p'])}: "
                f"**{verdict}** at alpha = {cmp['alpha']}."
            )
    else:
        lines.append("- ETM GHS+SF was not evaluated.")
    lines += [
        "",
        "Representations ranked by their best method (mean f1; and the mean over "
        "LBP, SIFT, HOG and GLCM, which every paper representation has):",
        "",
    ]
    for r in check["representation_ranking"]:
        base = r["baseline_features_f1_mean"]
        lines.append(
            f"{r['rank']}. **{r['representation']}**: best `{r['best_method']}` "
            f"{r['best_f1_mean']:.3f}" + ("" if base is None else f"; baseline features {base:.3f}")
        )
    lines += [
        "",
        f"## Significance: `{ev.best.name}` against every other method",
        "",
        "Fisher's randomisation test (paired sign-flip of the fold f1 differences) and "
        "Student's paired t-test, alpha = 0.05.",
        "",
        "| other | f1 | difference | randomisation p | t | t-test p | significant (rand. / t) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in sig:
        lines.append(
            f"| `{s['other']}` | {s['mean_b']:.3f} | {s['mean_difference']:+.3f} "
            f"| {_p(s['randomization_p'])} | {s['t_statistic']:.3g} | {_p(s['t_p'])} "
            f"| {'yes' if s['significant_randomization'] else 'no'} / "
            f"{'yes' if s['significant_t'] else 'no'} |"
        )
    if pixel_sig:
        lines += [
            "",
            f"The same tests on the fold pixel f1 (`{ev.best_by('pixel_f1').name}`, the best "
            "by mean pixel f1, against every other):",
            "",
            "| other | pixel f1 | difference | randomisation p | t-test p |",
            "|---|---|---|---|---|",
        ]
        for s in pixel_sig:
            lines.append(
                f"| `{s['other']}` | {s['mean_b']:.3f} | {s['mean_difference']:+.3f} "
                f"| {_p(s['randomization_p'])} | {_p(s['t_p'])} |"
            )
    t = ev.timings
    lines += ["", "## Timings (seconds)", "", "| stage | s |", "|---|---|"]
    lines.append(f"| choosing the resolution | {t.get('plan', 0):.1f} |")
    for name, sec in t.get("extract", {}).items():
        lines.append(f"| read + extract + representations {name} | {sec:.1f} |")
    lines.append(f"| features (all) | {sum(t.get('features', {}).values()):.1f} |")
    lines.append(f"| fits ({c['n_jobs']} job(s), wall) | {t.get('fit_total', 0):.1f} |")
    lines.append(f"| **total** | **{t.get('total', 0):.1f}** |")
    lines += [
        "",
        "Per representation and feature (all surfaces): "
        + ", ".join(f"{k} {v:.1f}" for k, v in t.get("features", {}).items())
        + ".",
    ]
    per_point = t.get("us_per_point", {})
    if per_point:
        lines += [
            "",
            "Microseconds per point of the data set (read + extract + representations, then "
            "each representation and feature; `3d:` are the dense 3D descriptors): "
            + ", ".join(f"{k} {v:.3g}" for k, v in per_point.items())
            + ".",
        ]
    lines.append("")
    return "\n".join(lines)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_report(
    evaluation: Evaluation, outdir: str | os.PathLike[str], *, overwrite: bool = False
) -> Path:
    """Write the report files (see the module docstring) into ``outdir``; returns it.

    Examples
    --------
    The files of a report, and the columns of its ``results.csv`` (one row per method and
    fold):

    >>> REPORT_FILES[:3]
    ('results.csv', 'summary.csv', 'summary.md')
    >>> RESULT_COLUMNS[:6]
    ('method', 'representation', 'feature', 'split', 'fold', 'f1')
    """
    ev = evaluation
    summary = ev.summary()
    sig = ev.significance()
    pixel_sig = ev.significance(metric="pixel_f1") if len(ev.methods) > 1 else []
    check = ev.paper_check()
    with atomic_output_dir(outdir, overwrite=overwrite) as tmp:
        (tmp / "results.csv").write_text(_csv(ev.rows, RESULT_COLUMNS), encoding="utf-8")
        cols = list(summary[0])
        (tmp / "summary.csv").write_text(_csv(summary, cols), encoding="utf-8")
        sig_cols = list(sig[0]) if sig else ["method", "other"]
        (tmp / "significance.csv").write_text(_csv(sig + pixel_sig, sig_cols), encoding="utf-8")
        (tmp / "summary.md").write_text(
            _summary_md(ev, summary, sig, check, pixel_sig), encoding="utf-8"
        )
        fig = boxplot_figure(ev)
        fig.savefig(tmp / "boxplot.png", metadata={"Software": None})
        b = ev.blocks
        train = np.flatnonzero(
            np.isin(b.groups, [s["index"] for s in ev.config["surfaces"] if s["split"] == "train"])
        )
        names = {s["index"]: s["name"] for s in ev.config["surfaces"]}
        fold_rows = [
            {
                "surface": names[int(b.groups[i])],
                "row": int(b.origins_px[i, 0]),
                "col": int(b.origins_px[i, 1]),
                "u": float(b.centres[i, 0]),
                "v": float(b.centres[i, 1]),
                "label": int(b.labels[i]),
                "tile": int(ev.folds.tiles[j]),
                "fold": int(ev.folds.test_fold[j]),
            }
            for j, i in enumerate(train)
        ]
        (tmp / "folds.csv").write_text(
            _csv(fold_rows, ["surface", "row", "col", "u", "v", "label", "tile", "fold"]),
            encoding="utf-8",
        )
        (tmp / "timings.json").write_text(
            json.dumps(_jsonable(ev.timings), indent=2) + "\n", encoding="utf-8"
        )
        doc = {**ev.config, "paper_check": check, "best": ev.best.name, "files": list(REPORT_FILES)}
        (tmp / "evaluation.json").write_text(
            json.dumps(_jsonable(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8"
        )
    log.debug("report written to %s", outdir)
    return Path(outdir)
