"""The summary of a batch per group, as text and JSON, and its figures.

Missions: runs, status counts, successes and the success rate with its Wilson 95 % score interval (the binomial
interval that stays inside [0, 1] and is honest for few runs or rates near 0 and 1; ``scipy.stats.binomtest``),
failure reasons with their counts, and quantiles (10 %, 50 %, 90 %, with n, mean, min, max) of the marker position
error (runs that detected the marker), the sim time to detection and the sim time to arrival (successful runs).
Tracking: status counts, failures, and quantiles of te_5, age_5, expected_age and events/s.
Figures (PNG): ``success_by_group.png`` (missions: the rates with their intervals) and ``distributions.png``
(box plots per group).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

MISSION_QUANTITIES = ("marker_position_error_m", "sim_time_to_detection", "sim_time_to_arrival")
TRACK_QUANTITIES = ("te_5", "age_5", "expected_age", "events_per_second")


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """The Wilson score 95 % interval of a success rate (``(0, 1)`` without runs)."""
    if n == 0:
        return (0.0, 1.0)
    from scipy.stats import binomtest

    ci = binomtest(successes, n).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def quantiles(values) -> dict[str, Any]:
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0}
    q10, q50, q90 = np.quantile(v, [0.1, 0.5, 0.9])
    return {
        "n": int(v.size),
        "mean": float(v.mean()),
        "min": float(v.min()),
        "q10": float(q10),
        "median": float(q50),
        "q90": float(q90),
        "max": float(v.max()),
    }


def _failure(row: dict) -> str:
    """A failure's reason as a category: the mission's reason, ``timeout``, ``error: <type>``, ``worker died``."""
    reason = str(row.get("reason") or "")
    if row.get("status") == "error":
        return ":".join(reason.split(":")[:2]).strip()
    return reason


def _groups(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(str(r.get("group")), []).append(r)
    return dict(sorted(out.items()))


def summarise(rows: list[dict]) -> dict[str, dict[str, Any]]:
    """The summary per group of a batch's rows (module doc)."""
    out = {}
    for group, rs in _groups(rows).items():
        statuses: dict[str, int] = {}
        for r in rs:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        failures: dict[str, int] = {}
        for r in rs:
            if not r.get("success"):
                failures[_failure(r)] = failures.get(_failure(r), 0) + 1
        s: dict[str, Any] = {"runs": len(rs), "statuses": statuses}
        if rs[0].get("kind") == "mission":
            k = sum(bool(r.get("success")) for r in rs)
            lo, hi = wilson_interval(k, len(rs))
            s |= {"successes": k, "success_rate": k / len(rs), "wilson95": [lo, hi]}
            s["failure_reasons"] = dict(sorted(failures.items(), key=lambda kv: -kv[1]))
            for q in MISSION_QUANTITIES:
                s[q] = quantiles(r.get(q) for r in rs if q != "sim_time_to_arrival" or r.get("success"))
        else:
            s["failure_reasons"] = dict(sorted(failures.items(), key=lambda kv: -kv[1]))
            for q in TRACK_QUANTITIES:
                s[q] = quantiles(r.get(q) for r in rs if r.get("status") == "ok")
        out[group] = s
    return out


def _fmt(q: dict, key: str = "median", fmt: str = ".3f") -> str:
    return "-" if not q.get("n") else format(q[key], fmt)


def text(summary: dict[str, dict[str, Any]]) -> str:
    """The summary as lines for a terminal."""
    lines = []
    for group, s in summary.items():
        if "success_rate" in s:
            lo, hi = s["wilson95"]
            lines.append(
                f"{group}: {s['successes']}/{s['runs']} succeeded ({100 * s['success_rate']:.0f} %, Wilson 95 % "
                f"{100 * lo:.0f}-{100 * hi:.0f} %); marker error median {_fmt(s['marker_position_error_m'])} m "
                f"(q90 {_fmt(s['marker_position_error_m'], 'q90')}), time to arrival median "
                f"{_fmt(s['sim_time_to_arrival'], fmt='.1f')} s"
            )
        else:
            ok = s["statuses"].get("ok", 0)
            lines.append(
                f"{group}: {ok}/{s['runs']} ran; te_5 median {_fmt(s['te_5'])} px, age_5 median "
                f"{_fmt(s['age_5'])}, events/s median {_fmt(s['events_per_second'], fmt=',.0f')}"
            )
        for reason, n in s["failure_reasons"].items():
            lines.append(f"    {n} x {reason}")
    return "\n".join(lines)


def write_summary(summary: dict, rows: list[dict], out: Path) -> list[Path]:
    """``OUT/summary.json`` and the figures; returns the files written."""
    path = out / "summary.json"
    path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return [path, *figures(summary, rows, out / "figures")]


def figures(summary: dict, rows: list[dict], folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    groups = list(summary)
    written = []
    if groups and "success_rate" in summary[groups[0]]:
        fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(groups) + 2), 3.6), dpi=110)
        rate = np.array([summary[g]["success_rate"] for g in groups])
        lo = np.array([summary[g]["wilson95"][0] for g in groups])
        hi = np.array([summary[g]["wilson95"][1] for g in groups])
        x = np.arange(len(groups))
        ax.bar(x, rate, color="tab:blue", alpha=0.7)
        ax.errorbar(x, rate, yerr=[rate - lo, hi - rate], fmt="none", ecolor="k", capsize=4)
        for i, g in enumerate(groups):
            ax.text(i, 1.02, f"{summary[g]['successes']}/{summary[g]['runs']}", ha="center", fontsize=8)
        ax.set_xticks(x, [g.replace(" ", "\n") for g in groups], fontsize=7)
        ax.set_ylim(0, 1.1)
        ax.set_ylabel("success rate (Wilson 95 % interval)")
        fig.tight_layout()
        fig.savefig(folder / "success_by_group.png")
        plt.close(fig)
        written.append(folder / "success_by_group.png")
    written.append(_distributions(plt, summary, rows, folder / "distributions.png"))
    return written


def _distributions(plt, summary: dict, rows: list[dict], path: Path) -> Path:
    groups = list(summary)
    mission = groups and "success_rate" in summary[groups[0]]
    quantities = MISSION_QUANTITIES if mission else TRACK_QUANTITIES
    by_group = {g: [r for r in rows if str(r.get("group")) == g] for g in groups}
    fig, axes = plt.subplots(1, len(quantities), figsize=(4.2 * len(quantities), 3.8), dpi=110, squeeze=False)
    for ax, q in zip(axes[0], quantities):
        data = [
            [float(r[q]) for r in by_group[g] if r.get(q) is not None and np.isfinite(float(r[q]))]
            for g in groups
        ]
        ax.boxplot([d if d else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(groups) + 1), [g.replace(" ", "\n") for g in groups], fontsize=7)
        ax.set_title(q, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
