#!/usr/bin/python3
"""Plots and report.html of one or more rig runs (`nmpcm-rig report RUN [RUN...]`).

nmpcm-rig exports each run's log to CSV and its figures to report.json, then calls
  nmpcm_report.py --out DIR LABEL=RUN_DIR [LABEL=RUN_DIR ...]
where RUN_DIR holds csv/NMPCM_*.csv and report.json. Writes into DIR one PNG per
figure (several runs overlaid) and a self-contained report.html (images embedded
as data URIs, metric tables from report.json). Debian's python3-matplotlib.
"""
import argparse
import base64
import csv
import html
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

U1_MIN, U1_MAX, TORQUE_MAX = 17.5, 25.0, 0.1  # DESIGN.md input bounds


def read_csv(path):
    """Columns of a CSV as float arrays (missing file: empty dict)."""
    if not os.path.exists(path):
        return {}
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 1:
        return {}
    head, body = rows[0], rows[1:]
    out = {}
    for i, name in enumerate(head):
        col = []
        for r in body:
            try:
                col.append(float(r[i]))
            except (ValueError, IndexError):
                col.append(float("nan"))
        out[name] = np.array(col)
    return out


class Run:
    def __init__(self, label, folder):
        self.label = label
        self.folder = folder
        c = os.path.join(folder, "csv")
        self.truth = read_csv(os.path.join(c, "NMPCM_TRUTH.csv"))
        self.timing = read_csv(os.path.join(c, "NMPCM_TIMING.csv"))
        self.command = read_csv(os.path.join(c, "NMPCM_COMMAND.csv"))
        self.end = read_csv(os.path.join(c, "NMPCM_SESSION_END.csv"))
        with open(os.path.join(folder, "report.json")) as f:
            self.report = json.load(f)

    def t(self, table):
        return table["utime"] * 1e-6 if "utime" in table else np.array([])


def stacked(rows, height, title, path, draw_row):
    """A column of plots sharing the time axis: draw_row(ax, k) fills row k and returns its y label."""
    fig, axes = plt.subplots(rows, 1, figsize=(9, height), sharex=True)
    for k in range(rows):
        ax = axes[k]
        ax.set_ylabel(draw_row(ax, k))
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig_position(runs, path):
    def row(ax, k):
        name = "xyz"[k]
        for i, r in enumerate(runs):
            if not r.truth:
                continue
            t = r.t(r.truth)
            ax.plot(t, r.truth[name], label=r.label)
            if i == 0:
                ax.plot(t, r.truth["ref_pos_W_m_%d" % k], "k--", lw=1, label="reference")
        return "%s [m]" % name

    stacked(3, 8, "Position and reference", path, row)


def fig_attitude(runs, path):
    names = [("phi", "ref_att_rad_0"), ("theta", "ref_att_rad_1"), ("psi", "ref_yaw_rad")]

    def row(ax, k):
        name, ref = names[k]
        for i, r in enumerate(runs):
            if not r.truth:
                continue
            t = r.t(r.truth)
            ax.plot(t, np.degrees(r.truth[name]), label=r.label)
            if i == 0:
                att_mode = r.truth.get("ref_mode", np.zeros_like(t)) == 1
                refv = np.where(att_mode | (k == 2), np.degrees(r.truth[ref]), np.nan)
                ax.plot(t, refv, "k--", lw=1, label="reference")
        return "%s [deg]" % name

    stacked(3, 8, "Attitude and its references (roll/pitch references exist in attitude mode)", path, row)


def fig_inputs(runs, path):
    bounds = [(U1_MIN, U1_MAX), (-TORQUE_MAX, TORQUE_MAX), (-TORQUE_MAX, TORQUE_MAX), (-TORQUE_MAX, TORQUE_MAX)]
    units = ["U1 [N]", "U2 [N m]", "U3 [N m]", "U4 [N m]"]

    def row(ax, k):
        for r in runs:
            if r.timing:
                ax.plot(r.t(r.timing), r.timing["u_%d" % k], label=r.label, lw=1)
        for b in bounds[k]:
            ax.axhline(b, color="r", ls=":", lw=1)
        return units[k]

    stacked(4, 9, "Inputs applied to the plant, with their bounds", path, row)


def fig_rotors(runs, path):
    def row(ax, k):
        for r in runs:
            if r.timing:
                ax.plot(r.t(r.timing), r.timing["rotor_cmd_radps_%d" % k], label=r.label, lw=1)
        return "rotor %d [rad/s]" % k

    stacked(4, 9, "Rotor speed commands", path, row)


def fig_series_hist(runs, column, ylabel, title, path, scale=1.0):
    fig, (a, h) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 1]})
    for r in runs:
        if not r.timing or column not in r.timing:
            continue
        v = r.timing[column] * scale
        a.plot(r.t(r.timing), v, label=r.label, lw=1)
        if v.size:
            h.hist(v, bins=40, alpha=0.5, label=r.label)
    a.set_xlabel("t [s]")
    a.set_ylabel(ylabel)
    a.grid(True, alpha=0.3)
    a.legend(loc="best", fontsize=8)
    h.set_xlabel(ylabel)
    h.set_ylabel("ticks")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig_latency(runs, path):
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for r in runs:
        if r.timing:
            axes[0].plot(r.t(r.timing), r.timing["round_trip_wall_ns"] * 1e-3, label=r.label, lw=1)
        if r.command:
            axes[1].plot(r.t(r.command), r.command["t_tx_us"] - r.command["t_rx_us"], label=r.label, lw=1)
    axes[0].set_ylabel("host round trip [us]")
    axes[1].set_ylabel("MCU rx -> tx [us]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Latency: host wall clock (frame written -> answer decoded) and on the MCU")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig_link(runs, path):
    keys = ["frames_sent", "frames_received", "crc_errors", "dropped", "timeouts"]
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / max(1, len(runs))
    x = np.arange(len(keys))
    for i, r in enumerate(runs):
        link = r.report.get("link", {})
        vals = [float(link.get(k, 0) or 0) for k in keys]
        bars = ax.bar(x + i * width, vals, width, label=r.label)
        for b, v in zip(bars, vals):
            ax.text(b.get_x() + b.get_width() / 2, b.get_height(), "%d" % v, ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x + width * (len(runs) - 1) / 2)
    ax.set_xticklabels(keys)
    ax.set_yscale("symlog")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Link counters (host side)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


FIGURES = [
    ("position.png", "Position and reference per axis", fig_position),
    ("attitude.png", "Attitude and references", fig_attitude),
    ("inputs.png", "Inputs with their bounds", fig_inputs),
    ("rotors.png", "Rotor commands", fig_rotors),
    ("solve_time.png", "Solve time", lambda runs, p: fig_series_hist(
        runs, "solve_us", "solve time [us]", "Solve time per tick and its histogram", p)),
    ("qp_iterations.png", "QP iterations", lambda runs, p: fig_series_hist(
        runs, "qp_iterations", "QP iterations", "QP (IPOPT for nmpc-ipopt) iterations per tick", p)),
    ("latency.png", "Latency", fig_latency),
    ("link.png", "Link counters", fig_link),
]


def fmt(v, f="%.4g"):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f % v
    return html.escape(str(v))


def metrics_table(runs):
    rows = [
        ("controller", lambda r: r.report.get("controller")),
        ("scenario", lambda r: r.report.get("scenario")),
        ("seed", lambda r: r.report.get("seed")),
        ("delay", lambda r: r.report.get("delay")),
        ("metric set", lambda r: r.report.get("metric_set")),
        ("scoring window [s]", lambda r: "%.3f - %.3f (%s)" % (
            r.report["scoring"]["start_s"], r.report["scoring"]["end_s"], r.report["scoring"]["start_source"])),
        ("position error RMSE [m]", lambda r: r.report["tracking"].get("rmse_m")),
        ("position error p95 [m]", lambda r: r.report["tracking"].get("p95_m")),
        ("position error max [m]", lambda r: r.report["tracking"].get("max_m")),
        ("position error final [m]", lambda r: r.report["tracking"].get("final_m")),
        ("RMSE x / y / z [m]", lambda r: " / ".join(
            fmt(r.report["tracking"]["axes"][a].get("rmse_m")) for a in "xyz")),
        ("yaw error RMSE / max [rad]", lambda r: "%s / %s" % (
            fmt(r.report["yaw"].get("rmse_rad")), fmt(r.report["yaw"].get("max_rad")))),
        ("roll / pitch error RMSE [rad]", lambda r: "%s / %s" % (
            fmt(r.report["attitude"]["roll"]["rmse_rad"]), fmt(r.report["attitude"]["pitch"]["rmse_rad"]))),
        ("effort U1 [N s]", lambda r: r.report["effort"]["u1"]),
        ("effort U2/U3/U4 [N m s]", lambda r: "%.4g / %.4g / %.4g" % tuple(
            r.report["effort"][k] for k in ("u2", "u3", "u4"))),
        ("ticks at a bound U1/U2/U3/U4", lambda r: " / ".join(
            str(r.report["input_bound_ticks"][k]) for k in ("u1", "u2", "u3", "u4"))),
        ("settling time 5 % [s]", lambda r: r.report["tracking"].get("settling_time_s")),
        ("overshoot [%]", lambda r: r.report["tracking"].get("overshoot_pct")),
        ("rise time [s]", lambda r: r.report["tracking"].get("rise_time_s")),
        ("IAE", lambda r: r.report["tracking"].get("iae")),
        ("ISE", lambda r: r.report["tracking"].get("ise")),
        ("ITAE", lambda r: r.report["tracking"].get("itae")),
        ("ITSE", lambda r: r.report["tracking"].get("itse")),
        ("final error [m]", lambda r: r.report["tracking"].get("final_error_m")),
        ("U1 max [N]", lambda r: r.report["tracking"]["u_max"][0]),
        ("U2/U3/U4 max [N m]", lambda r: "%.4g / %.4g / %.4g" % tuple(r.report["tracking"]["u_max"][1:4])),
        ("input-bound violations", lambda r: r.report["constraints"]["input_violations"]),
        ("solve p50 [us]", lambda r: r.report["timing"]["solve_us"]["p50"]),
        ("solve p99 [us]", lambda r: r.report["timing"]["solve_us"]["p99"]),
        ("solve max [us]", lambda r: r.report["timing"]["solve_us"]["max"]),
        ("QP iterations max", lambda r: r.report["timing"]["qp_iterations"]["max"]),
        ("real-time factor", lambda r: r.report.get("realtime_factor")),
    ]
    out = ["<table><tr><th>figure</th>%s</tr>" % "".join("<th>%s</th>" % html.escape(r.label) for r in runs)]
    for name, get in rows:
        cells = []
        for r in runs:
            try:
                cells.append("<td>%s</td>" % fmt(get(r)))
            except (KeyError, IndexError, TypeError):
                cells.append("<td>-</td>")
        out.append("<tr><td>%s</td>%s</tr>" % (html.escape(name), "".join(cells)))
    out.append("</table>")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    a = ap.parse_args()
    runs = []
    for spec in a.runs:
        label, _, folder = spec.partition("=")
        runs.append(Run(label, folder))
    os.makedirs(a.out, exist_ok=True)
    written = []
    for name, _, fn in FIGURES:
        p = os.path.join(a.out, name)
        fn(runs, p)
        written.append(name)
    parts = ["<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>nmpcm-rig report</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
             "img{max-width:100%}</style></head><body>",
             "<h1>nmpcm-rig report: %s</h1>" % html.escape(", ".join(r.label for r in runs)),
             "<h2>Figures</h2>", metrics_table(runs)]
    for name, title, _ in FIGURES:
        with open(os.path.join(a.out, name), "rb") as f:
            data = base64.b64encode(f.read()).decode("ascii")
        parts.append("<h2>%s</h2><img alt=\"%s\" src=\"data:image/png;base64,%s\">" % (
            html.escape(title), html.escape(name), data))
    parts.append("</body></html>")
    with open(os.path.join(a.out, "report.html"), "w") as f:
        f.write("\n".join(parts))
    for name in written + ["report.html"]:
        print(os.path.join(a.out, name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
