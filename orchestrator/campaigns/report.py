"""What a campaign directory holds: ``status`` (counts, time, the slowest and failed cases) and
``report`` (report.md with tables and figures: heatmaps over two factors for grids; histograms,
percentiles, scatter plots and the worst cases for sampled designs)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .store import CAMPAIGN_JSON, FIGURES, REPORT, STATUSES, read_record, read_rows


def load_dir(out_dir: Path):
    """The record and rows of a campaign folder; FileNotFoundError if it holds none, CampaignError
    naming the file if one is unreadable."""
    out_dir = Path(out_dir)
    record_file = out_dir / CAMPAIGN_JSON
    try:
        is_record = record_file.is_file()
    except (OSError, ValueError) as err:
        raise FileNotFoundError(f"{str(out_dir)[:200]}: {err}") from None
    if not is_record:
        raise FileNotFoundError(f"{out_dir}: no {CAMPAIGN_JSON}: not a campaign directory "
                                f"(made by `python -m orchestrator campaign run FILE -o DIR`)")
    return read_record(out_dir), read_rows(out_dir)


def columns(record: dict, rows) -> tuple[list[str], list[str]]:
    """(factor columns, metric columns) of the rows."""
    doc = record["campaign"]
    factors, targets = list(doc["factors"]), set(doc.get("set", {}))
    from .spec import RESERVED_COLUMNS as RESERVED  # (spec's schema checking: the client's, not a worker's)
    return factors, [c for c in rows.columns if c not in RESERVED and c not in factors and c not in targets]


def status(out_dir: Path) -> str:
    record, rows = load_dir(out_dir)
    total = record["cases"]
    keys = set(record.get("case_keys", []))
    current = rows[rows["case"].isin(keys)] if len(rows) else rows
    counts = {s: int((current["status"] == s).sum()) if len(current) else 0 for s in STATUSES}
    missing = total - sum(counts.values())
    lines = [f"{record['campaign']['name']}: {total} cases: " + ", ".join(f"{counts[s]} {s}" for s in STATUSES)
             + f", {missing} not run yet"]
    if len(current):
        used = float(current["wall_s"].sum())
        mean = float(current["wall_s"].mean())
        workers = max(1, current["worker"].nunique())
        left = (missing + counts["fault"] + counts["timeout"] + counts["crashed"]) * mean / workers
        lines.append(f"time used: {used:.1f} s of case wall time on {workers} workers; mean {mean:.2f} s per case"
                     + (f"; about {left:.0f} s left for the cases not ok" if left > 0 else "; none left to run"))
        slow = current.nlargest(min(5, len(current)), "wall_s")
        lines.append("slowest: " + ", ".join(f"#{int(r['index'])} {r['wall_s']:.2f} s" for _, r in slow.iterrows()))
        failed = current[current["status"] != "ok"]
        for _, r in failed.head(20).iterrows():
            lines.append(f"  #{int(r['index'])} {r['status']}: {r['reason']}")
        if len(failed) > 20:
            lines.append(f"  ... and {len(failed) - 20} more")
    return "\n".join(lines)


# The unit a metric's value has by its kind, where its spec gives none ("1": a pure number)
KIND_UNITS = {"settling_time": "s", "overshoot": "%", "fraction_at_limit": "share of time"}


def factor_label(doc: dict, name: str) -> str:
    """A factor's axis label: its label (default its key) and its unit, if the file gives one."""
    spec = doc["factors"].get(name, {})
    return _with_unit(spec.get("label", name), spec.get("unit"))


def metric_label(doc: dict, column: str) -> str:
    """A metric column's label: its spec's label or name, and the unit of its value."""
    spec = next((m for m in doc.get("metrics", []) if m["name"] == column), None)
    if spec is None:  # a field of another package's metric ("<name>.<field>"): named as it is
        return column
    unit = spec.get("unit") or KIND_UNITS.get(spec["kind"])
    if spec["kind"] == "total_variation":
        unit = f"x {spec['limit']}" if "limit" in spec else unit
    return _with_unit(spec.get("label", column), unit)


def _with_unit(label: str, unit: str | None) -> str:
    return f"{label} ({unit})" if unit and unit != "1" else label


def _text_colour(rgba) -> str:
    """Black on a light cell, white on a dark one (relative luminance, WCAG)."""
    r, g, b = (c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgba[:3])
    return "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.18 else "white"


def _fmt(x) -> str:
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            return "never" if x > 0 else ("–" if math.isnan(x) else "-inf")
        return f"{x:.4g}"
    return str(x)


MAX_SENSITIVITY_METRICS = 12


def sensitivity_lines(design: dict, factors: list[str], rows, metrics: list[str]) -> list[str]:
    """Sobol' first-order and total indices per metric (the first 12 that vary) of a saltelli design."""
    from .sensitivity import sobol_indices
    lines = ["## Sensitivity: Sobol' indices", "",
             "First-order S1 and total ST indices (SALib, ± the 95 % bootstrap half-width); a case whose "
             "metric is not finite counts at the metric's largest finite value.", ""]
    shown = 0
    for m in metrics:
        if shown == MAX_SENSITIVITY_METRICS:
            break
        v = rows[m].to_numpy(dtype=float)
        if not np.isfinite(v).any() or np.nanmax(v) == np.nanmin(v):
            continue
        try:
            s = sobol_indices(design, factors, rows, m)
        except ValueError as err:
            return lines + [str(err), ""]
        shown += 1
        lines += [f"**{m}**" + (f" ({s['replaced']} cases not finite)" if s["replaced"] else ""), "",
                  "| factor | S1 | ST |", "| --- | ---: | ---: |"]
        for f in sorted(factors, key=lambda f: -s["indices"][f]["ST"]):
            i = s["indices"][f]
            lines.append(f"| {f} | {i['S1']:.3f} ± {i['S1_conf']:.3f} | {i['ST']:.3f} ± {i['ST_conf']:.3f} |")
        lines.append("")
    return lines


def report(out_dir: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    record, rows = load_dir(out_dir)
    doc = record["campaign"]
    factors, metrics = columns(record, rows)
    figures = out_dir / FIGURES
    figures.mkdir(exist_ok=True)

    def save(fig, stem: str) -> str:
        """The figure as figures/<stem>.png; its markdown line."""
        fig.tight_layout()
        fig.savefig(figures / f"{stem}.png", dpi=100)
        plt.close(fig)
        return f"![{stem}](figures/{stem}.png)"
    name = doc["name"]
    lines = [f"# Campaign {name}", "",
             f"Generated by `python -m orchestrator campaign report {out_dir}` from `{out_dir / 'results.parquet'}`: "
             f"{record['cases']} cases of `{record['system']}` ({doc['design']['type']} design"
             + (f", seed {doc['design']['seed']}" if "seed" in doc["design"] else "") + ").", ""]
    counts = {s: int((rows["status"] == s).sum()) if len(rows) else 0 for s in STATUSES}
    lines += ["| status | cases |", "| --- | ---: |"] + [f"| {s} | {counts[s]} |" for s in STATUSES] + [""]
    ok = rows[rows["status"] == "ok"] if len(rows) else rows
    if not len(ok):
        lines.append("No case finished ok.")
        (out_dir / REPORT).write_text("\n".join(lines) + "\n")
        return out_dir / REPORT

    lines += ["## Metrics over the cases that finished ok", "",
              "| metric | min | p5 | p50 | p95 | p99 | max | mean |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for m in metrics:
        v = ok[m].to_numpy(dtype=float)
        finite = v[np.isfinite(v)]
        if not len(finite):
            lines.append(f"| {m} | " + " | ".join(["–"] * 7) + " |")
            continue
        q = np.percentile(finite, [5, 50, 95, 99])
        lines.append(f"| {m} | {_fmt(finite.min())} | " + " | ".join(_fmt(x) for x in q) +
                     f" | {_fmt(finite.max())} | {_fmt(finite.mean())} |" +
                     ("" if len(finite) == len(v) else f" ({len(v) - len(finite)} not finite)"))
    lines.append("")

    numeric = [f for f in factors if np.issubdtype(rows[f].dtype, np.number)]
    if doc["design"]["type"] == "grid" and len(factors) >= 2:
        a, b = sorted(factors, key=lambda f: -rows[f].nunique())[:2]
        rest = [f for f in factors if f not in (a, b)]
        lines += [f"## Heatmaps over {a} and {b}", "",
                  "One panel per combination of the other factors (" + (", ".join(rest) or "none") + "; over 12 "
                  "combinations: the median over them); each cell the median of its cases; blank: no case "
                  "finished ok.", ""]
        facets = [()] if not rest else sorted({tuple(r) for r in ok[rest].itertuples(index=False)}, key=str)
        if len(facets) > 12:  # too many panels: the median over the other factors instead
            facets = [()]
        for m in metrics:
            n = len(facets)
            ncols = min(n, 3)
            nrows = (n + ncols - 1) // ncols
            width = 1.0 + 0.8 * ok[a].nunique()
            height = 1.0 + 0.5 * ok[b].nunique()
            fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols + 1, height * nrows + 0.5), squeeze=False)
            for k, facet in enumerate(facets):
                ax = axes[k // ncols][k % ncols]
                part = ok
                for f, v in zip(rest if facet else (), facet):
                    part = part[part[f] == v]
                table = part.pivot_table(index=b, columns=a, values=m, aggfunc="median")
                data = table.to_numpy(dtype=float)
                im = ax.imshow(np.where(np.isfinite(data), data, np.nan), aspect="auto", origin="lower", cmap="viridis")
                ax.set_xticks(range(table.shape[1]), [_fmt(x) for x in table.columns], rotation=45, fontsize=8)
                ax.set_yticks(range(table.shape[0]), [_fmt(y) for y in table.index], fontsize=8)
                for (i, j), val in np.ndenumerate(data):
                    if np.isfinite(val):
                        ax.text(j, i, _fmt(val), ha="center", va="center", fontsize=7,
                                color=_text_colour(im.cmap(im.norm(val))))
                title = (", ".join(f"{factor_label(doc, f)} = {_fmt(v)}" for f, v in zip(rest, facet)) if facet
                         else metric_label(doc, m))
                ax.set(xlabel=factor_label(doc, a), ylabel=factor_label(doc, b), title=title)
                fig.colorbar(im, ax=ax, label=metric_label(doc, m))
            for k in range(n, nrows * ncols):
                axes[k // ncols][k % ncols].axis("off")
            if facets != [()]:
                fig.suptitle(metric_label(doc, m))
            lines.append(save(fig, f"heatmap_{m}"))
        lines.append("")
    else:
        lines += ["## Distributions", ""]
        for m in metrics:
            v = ok[m].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            if not len(v):
                continue
            fig, axes = plt.subplots(1, 1 + len(numeric), figsize=(3.2 * (1 + len(numeric)), 2.8), squeeze=False)
            axes[0][0].hist(v, bins=min(50, max(5, len(v) // 10)), color="#1f77b4")
            axes[0][0].set(title=f"{metric_label(doc, m)}: histogram", xlabel=metric_label(doc, m), ylabel="cases")
            for ax, f in zip(axes[0][1:], numeric):
                ax.scatter(ok[f], ok[m], s=6, alpha=0.6)
                ax.set(xlabel=factor_label(doc, f), ylabel=metric_label(doc, m))
            lines.append(save(fig, f"distribution_{m}"))
        lines.append("")
    if doc["design"]["type"] == "saltelli":
        cross = list(doc["design"].get("cross", ()))
        others = [f for f in factors if f not in cross]
        if not cross:
            lines += sensitivity_lines(doc["design"], factors, rows, metrics)
        else:
            lines += [f"## Sensitivity: Sobol' indices for each value of {', '.join(cross)}", ""]
        for level, part in (rows.groupby(cross) if cross else ()):  # each crossed value: a design of its own
            level = level if isinstance(level, tuple) else (level,)
            named = ", ".join(f"{f} = {v}" for f, v in zip(cross, level))
            lines += [f"### {named}", ""] + sensitivity_lines(doc["design"], others, part, metrics)[2:]
    if metrics:
        worst_by = metrics[0]
        worst = ok.sort_values(worst_by, ascending=False).head(10)
        lines += [f"## The worst cases by {worst_by}", "",
                  "| case | " + " | ".join(factors) + f" | {worst_by} | rerun as one logged run |",
                  "| ---: | " + " | ".join("---:" for _ in factors) + " | ---: | --- |"]
        for _, r in worst.iterrows():
            lines.append(f"| {int(r['index'])} | " + " | ".join(_fmt(r[f]) for f in factors) + f" | {_fmt(r[worst_by])} | "
                         f"`python -m orchestrator campaign rerun {out_dir} {int(r['index'])} -o case{int(r['index'])}.mcap` |")
        lines.append("")
    failed = rows[rows["status"] != "ok"]
    if len(failed):
        lines += ["## Cases that did not finish ok", "", "| case | " + " | ".join(factors) + " | status | reason |",
                  "| ---: | " + " | ".join("---:" for _ in factors) + " | --- | --- |"]
        for _, r in failed.head(50).iterrows():
            lines.append(f"| {int(r['index'])} | " + " | ".join(_fmt(r[f]) for f in factors) +
                         f" | {r['status']} | {str(r['reason'])[:200]} |")
        lines.append("")
    (out_dir / REPORT).write_text("\n".join(lines) + "\n")
    return out_dir / REPORT
