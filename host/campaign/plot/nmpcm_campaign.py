#!/usr/bin/python3
"""Envelope plots and campaign.html of a campaign folder (`nmpcm-rig campaign`).

The campaign writes DIR/campaign.json (every run with its parameter values, status,
pass/fail and metrics), then calls
  nmpcm_campaign.py DIR
which writes into DIR (`nmpcm_campaign.py --wait DIR`: imports first, then waits for a line
on stdin before it reads campaign.json, and exits drawing nothing at the end of its input):
  envelope-<k>-<controller>.png  per heat map of the spec and per controller: the pass
                                 rate and the median of the heat map's metric over the
                                 two parameters (other parameters and seeds pooled;
                                 values binned when a random sweep gives many)
  dist-<k>.png                   per summarised metric: its distribution per controller
  campaign.html                  self-contained (images as data URIs): verdict, gates,
                                 per-controller table, worst runs with their commands,
                                 the plots, per-cell table
Debian's python3-matplotlib.
"""
import base64
import html
import json
import math
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

MAX_LEVELS = 10  # more distinct values than this on an axis: binned into BINS bins
BINS = 6


def slug(s):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", s)


def axis_levels(values):
    """Sorted distinct values, or bin edges when there are too many (random sweeps)."""
    nums = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    distinct = sorted(set(nums)) if len(nums) == len(values) else sorted(set(map(str, values)))
    if len(distinct) <= MAX_LEVELS or not nums or len(nums) != len(values):
        return distinct, None
    lo, hi = min(nums), max(nums)
    edges = np.linspace(lo, hi, BINS + 1)
    return [0.5 * (edges[i] + edges[i + 1]) for i in range(BINS)], edges


def level_index(v, levels, edges):
    if edges is None:
        key = v if v in levels else str(v)
        return levels.index(key) if key in levels else None
    i = int(np.searchsorted(edges, v, side="right")) - 1
    return min(max(i, 0), len(levels) - 1)


def fmt_level(v):
    if isinstance(v, float):
        return "%.3g" % v
    return str(v)


def heatmap(summary, hm, k, controller, runs, out_dir):
    xs = [r["values"].get(hm["x"]) for r in runs]
    ys = [r["values"].get(hm["y"]) for r in runs]
    if any(v is None for v in xs + ys):
        return None
    xl, xe = axis_levels(xs)
    yl, ye = axis_levels(ys)
    npass = np.zeros((len(yl), len(xl)))
    nrun = np.zeros((len(yl), len(xl)))
    vals = [[[] for _ in xl] for _ in yl]
    for r, x, y in zip(runs, xs, ys):
        i, j = level_index(y, yl, ye), level_index(x, xl, xe)
        if i is None or j is None or r["status"] == "missing":
            continue
        nrun[i, j] += 1
        npass[i, j] += 1 if r["passed"] else 0
        m = r["metrics"].get(hm["metric"])
        if m is not None:
            vals[i][j].append(m)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(nrun > 0, npass / np.maximum(nrun, 1), np.nan)
    med = np.array([[np.median(c) if c else np.nan for c in row] for row in vals])

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, data, title, cmap, vmin, vmax in (
        (axes[0], rate, "pass rate", "RdYlGn", 0.0, 1.0),
        (axes[1], med, "median " + hm["metric"], "viridis", None, None),
    ):
        im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
        ax.set_xticks(range(len(xl)))
        ax.set_xticklabels([fmt_level(v) for v in xl], rotation=45 if len(xl) > 6 else 0)
        ax.set_yticks(range(len(yl)))
        ax.set_yticklabels([fmt_level(v) for v in yl])
        ax.set_xlabel(hm["x"] + (" (binned)" if xe is not None else ""))
        ax.set_ylabel(hm["y"] + (" (binned)" if ye is not None else ""))
        ax.set_title(title)
        for i in range(len(yl)):
            for j in range(len(xl)):
                if not math.isnan(data[i, j]):
                    txt = "%.0f%%" % (100 * data[i, j]) if ax is axes[0] else "%.3g" % data[i, j]
                    ax.text(j, i, txt, ha="center", va="center", fontsize=7, color="black")
        fig.colorbar(im, ax=ax)
    fig.suptitle("%s: %s (%d runs)" % (summary["name"], controller, int(nrun.sum())))
    fig.tight_layout()
    name = "envelope-%d-%s.png" % (k, slug(controller))
    fig.savefig(os.path.join(out_dir, name), dpi=110)
    plt.close(fig)
    return name


def distribution(summary, metric, k, out_dir):
    ctls = [c["controller"] for c in summary["controllers"]]
    data, labels = [], []
    for c in ctls:
        v = [r["metrics"].get(metric) for r in summary["runs"] if r["controller"] == c]
        v = [x for x in v if x is not None]
        if v:
            data.append(v)
            labels.append("%s (%d)" % (c, len(v)))
    if not data:
        return None
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(data) + 2), 4))
    ax.boxplot(data, labels=labels, showfliers=True)
    for i, v in enumerate(data):
        jitter = np.random.default_rng(i).uniform(-0.12, 0.12, len(v))
        ax.plot(np.full(len(v), i + 1) + jitter, v, ".", alpha=0.4, markersize=3)
    positive = all(x > 0 for v in data for x in v)
    if positive and max(max(v) for v in data) / max(min(min(v) for v in data), 1e-300) > 100:
        ax.set_yscale("log")
    ax.set_ylabel(metric)
    ax.set_title("%s: %s per controller" % (summary["name"], metric))
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    name = "dist-%d-%s.png" % (k, slug(metric))
    fig.savefig(os.path.join(out_dir, name), dpi=110)
    plt.close(fig)
    return name


def img(out_dir, name):
    with open(os.path.join(out_dir, name), "rb") as f:
        data = base64.b64encode(f.read()).decode()
    return '<img alt="%s" src="data:image/png;base64,%s">' % (html.escape(name), data)


def g(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "%.4g" % v
    return html.escape(str(v))


def stat_cell(st):
    if not st or not st.get("n"):
        return "-"
    return "%s / %s / %s" % (g(st["p50"]), g(st["p90"]), g(st["max"]))


def write_html(summary, plots, out_dir):
    t = summary["totals"]
    metrics = summary["metrics"]
    h = ["<!doctype html><html><head><meta charset='utf-8'><title>campaign %s</title>" % html.escape(summary["name"]),
         "<style>body{font-family:sans-serif;margin:2em;max-width:1300px}table{border-collapse:collapse;margin:1em 0}"
         "td,th{border:1px solid #bbb;padding:2px 6px;font-size:13px}th{background:#eee}"
         ".pass{color:#070}.fail{color:#b00;font-weight:bold}code{font-size:12px}img{max-width:100%}</style></head><body>"]
    h.append("<h1>Campaign %s</h1><p>%s</p>" % (html.escape(summary["name"]), html.escape(summary["description"])))
    verdict = "<span class='pass'>PASS</span>" if summary["ok"] else "<span class='fail'>FAIL</span>"
    h.append("<p>%s: %d of %d runs passed (%.1f %%); %d hangs, %d errors, %d not run, %d logs failing check. "
             "Criteria per run: <code>%s</code>. Generated %s from <code>%s</code>.</p>" % (
                 verdict, t["passed"], t["runs"], 100 * t["pass_rate"], t["timeouts"], t["errors"], t["missing"],
                 t["log_failures"], html.escape(summary["criteria"]), summary["generated_utc"],
                 html.escape(summary["spec"])))
    h.append("<table><tr><th>gate</th><th>holds</th><th>figures</th></tr>")
    for gt in summary["gates"]:
        h.append("<tr><td><code>%s</code></td><td class='%s'>%s</td><td>%s</td></tr>" % (
            html.escape(gt["gate"]), "pass" if gt["pass"] else "fail", "yes" if gt["pass"] else "no",
            html.escape(gt.get("error", gt.get("values", "")))))
    h.append("</table><h2>Per controller</h2><table><tr><th>controller</th><th>runs</th><th>pass rate</th>" +
             "".join("<th>%s<br>p50 / p90 / max</th>" % html.escape(m) for m in metrics) + "</tr>")
    for c in summary["controllers"]:
        h.append("<tr><td>%s</td><td>%d</td><td>%.1f %%</td>%s</tr>" % (
            html.escape(c["controller"]), c["runs"], 100 * c["pass_rate"],
            "".join("<td>%s</td>" % stat_cell(c["metrics"].get(m)) for m in metrics)))
    h.append("</table><h2>Worst runs</h2><table><tr><th>run</th><th>controller</th><th>cell</th><th>status</th>"
             "<th>value</th><th>reason</th><th>commands</th></tr>")
    for w in summary["worst"]:
        h.append("<tr><td>%s</td><td>%s</td><td>%s</td><td class='%s'>%s</td><td>%s = %s</td><td>%s</td>"
                 "<td><code>%s</code><br><code>%s</code></td></tr>" % (
                     w["id"], html.escape(w["controller"]), html.escape(w["cell"]),
                     "pass" if w["passed"] else "fail", html.escape(w["status"]) + ("" if w["passed"] else ", failed"),
                     html.escape(w["metric"]), g(w["value"]), html.escape(w["reason"]), html.escape(w["command"]),
                     html.escape(w["replay"])))
    h.append("</table><h2>Plots</h2>")
    for p in plots:
        h.append("<p>%s</p>" % img(out_dir, p))
    h.append("<h2>Per cell</h2><table><tr><th>controller</th><th>scenario</th><th>cell</th><th>runs</th>"
             "<th>pass rate</th>" + "".join("<th>%s<br>p50 / p90 / max</th>" % html.escape(m) for m in metrics) + "</tr>")
    for c in summary["cells"]:
        h.append("<tr><td>%s</td><td>%s</td><td>%s</td><td>%d</td><td>%.1f %%</td>%s</tr>" % (
            html.escape(c["controller"]), html.escape(c["scenario"]), html.escape(c["cell"] or "-"), c["runs"],
            100 * c["pass_rate"], "".join("<td>%s</td>" % stat_cell(c["metrics"].get(m)) for m in metrics)))
    rs = summary["resources"]
    h.append("</table><p>Rig process per run: max RSS p50 %s kB, max %s kB; wall time p50 %s s, max %s s.</p>" % (
        g(rs["max_rss_kb"].get("p50")), g(rs["max_rss_kb"].get("max")), g(rs["run_wall_s"].get("p50")),
        g(rs["run_wall_s"].get("max"))))
    h.append("</body></html>\n")
    with open(os.path.join(out_dir, "campaign.html"), "w") as f:
        f.write("\n".join(h))


def main(argv):
    wait = len(argv) == 3 and argv[1] == "--wait"
    if wait:
        argv = argv[:1] + argv[2:]
    if len(argv) != 2:
        print(__doc__)
        return 2
    out_dir = argv[1]
    if wait and not sys.stdin.readline().strip():
        return 0  # the campaign ended without a summary (interrupted): nothing to draw
    with open(os.path.join(out_dir, "campaign.json")) as f:
        summary = json.load(f)
    plots = []
    controllers = [c["controller"] for c in summary["controllers"]]
    for k, hm in enumerate(summary.get("heatmaps", [])):
        for c in controllers:
            runs = [r for r in summary["runs"] if r["controller"] == c]
            name = heatmap(summary, hm, k, c, runs, out_dir)
            if name:
                plots.append(name)
    for k, m in enumerate(summary["metrics"]):
        name = distribution(summary, m, k, out_dir)
        if name:
            plots.append(name)
    write_html(summary, plots, out_dir)
    print("campaign.html and %d plots in %s" % (len(plots), out_dir))
    return 0


if __name__ == "__main__":
    status = main(sys.argv)
    # Every file is written and closed: the interpreter's teardown (freeing matplotlib's and
    # numpy's modules, some 0.15 s of CPU) is skipped, as it would come after the last plot and
    # so at the end of every campaign.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
