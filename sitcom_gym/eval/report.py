"""Aggregating episode results into tables (terminal, CSV, JSON, Markdown) and sweep plots (PNG).

A *row* is one method configuration (method, proposal policy, n, horizon, temperature,
execute mode, ...) with per-task and average success rate, partial success rate, time per
real action, planning time per decision, and the git commit(s) its episodes ran on. The
average is the mean over tasks of the per-task rates (SimplerEnv's convention; equal to the
pooled rate when every task has the same number of episodes).
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

ROW_FIELDS = ("method", "policy", "num_candidates", "horizon", "temperature", "execute", "world_model",
              "rollout_temperature", "greedy_candidate", "domain", "image_size")


def row_label(key: dict) -> str:
    """A short human label of a row, e.g. ``sitcom-envsim n=5 l=10`` or ``sitcom-cem pop=8 l=10``."""
    from .methods import TRAJOPT_METHODS

    label = key["method"]
    if key["method"] in TRAJOPT_METHODS:  # policy-free: no proposal policy, no sampling temperature
        label += f" pop={key['num_candidates']} l={key['horizon']}"
        if key.get("execute") not in (None, "plan"):
            label += f" k={key['execute']}"
    elif key.get("num_candidates") is not None:
        label += f" n={key['num_candidates']} l={key['horizon']}"
        if key.get("policy") not in (None, "sft"):
            label += f" [{key['policy']}]"
        if key.get("temperature") not in (None, 1.0):
            label += f" T={key['temperature']:g}"
        if key.get("rollout_temperature"):
            label += f" rollout T={key['rollout_temperature']:g}"
        if key.get("greedy_candidate"):
            label += " +greedy"
        if key.get("execute") not in (None, "plan"):
            label += f" k={key['execute']}"
    if key.get("domain", "sim") != "sim":
        label += f" ({key['domain']})"
    return label


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _stats(results: list[dict]) -> dict:
    return {
        "episodes": len(results),
        "success": _mean([float(r["success"]) for r in results]),
        "partial_success": _mean([float(r["partial_success"]) for r in results]),
        "time_per_action_s": _mean([r["timing"]["per_action_s"] for r in results]),
        "time_per_decision_s": _mean([r["timing"]["per_decision_s"] for r in results]),
        "planning_per_decision_s": _mean([r["timing"]["planning_per_decision_s"] for r in results]),
    }


def aggregate(results: list[dict], tasks: list[str] | None = None) -> list[dict]:
    """Groups episode results into rows (in first-seen order) with per-task and average stats."""
    groups: dict[tuple, dict] = {}
    for r in results:
        spec = r["spec"]
        groups.setdefault(_row_key(spec), {}).setdefault(spec["task"], []).append(r)
    rows = []
    for key, by_task in groups.items():
        key_dict = dict(zip(ROW_FIELDS, key))
        order = [t for t in (tasks or sorted(by_task)) if t in by_task]
        per_task = {t: _stats(by_task[t]) for t in order}
        average = {
            "episodes": sum(s["episodes"] for s in per_task.values()),
            **{m: _mean([s[m] for s in per_task.values()])
               for m in ("success", "partial_success", "time_per_action_s", "time_per_decision_s",
                         "planning_per_decision_s")},
        }
        commits = sorted({r.get("commit", "unknown") for t in order for r in by_task[t]})
        rows.append({**key_dict, "label": row_label(key_dict), "tasks": per_task, "average": average,
                     "commit": ", ".join(commits)})
    return rows


PAIR_FIELDS = ("task", "seed", "domain", "image_size")  # what makes two methods' episodes the same episode


def paired_gaps(results: list[dict], baseline: str = "sft") -> list[dict]:
    """Each row's success minus ``baseline``'s on the same episodes, with its paired standard error.

    Every method of a run plays the same episodes (task, seed, domain, image size), so a row is
    compared with the baseline episode by episode: the gap is the mean of the per-episode success
    differences (pooled over tasks) and its standard error is their standard deviation over the
    square root of the number of pairs.

    Args:
        results: episode results, as :func:`aggregate` takes them.
        baseline: the method every other row is compared with.

    Returns:
        One dict per row with paired episodes, in the order rows first appear: ``label``,
        ``baseline``, ``pairs``, and ``gap`` and ``stderr`` as fractions (``stderr`` is None for a
        single pair). Empty when the baseline did not run.

    Raises:
        ValueError: a row played one episode twice (results of two configurations mixed).
    """
    def mixed(who):
        return lambda episode: f"{who} played episode {episode} twice: pass the results of one configuration."

    base = _successes([r for r in results if r["spec"]["method"] == baseline], lambda spec: (),
                      mixed(baseline)).get((), {})
    rows = _successes([r for r in results if r["spec"]["method"] != baseline], _row_key, mixed("A row"))
    return [_gap(row_label(dict(zip(ROW_FIELDS, key))), baseline, base, episodes)
            for key, episodes in rows.items() if set(episodes) & set(base)]


# What stays fixed when two runs are compared row by row (the rest, e.g. the world model, the
# proposal policy or the rollout temperature, is what the runs may differ in).
RUN_PAIR_FIELDS = ("method", "num_candidates", "horizon", "execute", "domain", "image_size")


def paired_run_gaps(baseline_results: list[dict], results: list[dict], baseline: str = "baseline run",
                    match: tuple[str, ...] = RUN_PAIR_FIELDS) -> list[dict]:
    """Each row of one run minus the matching row of another run, on the episodes both played.

    Rows of the two runs are matched by the row fields ``match`` (by default a method at one n,
    horizon and execute mode), so the runs may differ in anything else, e.g. the world model.
    Episodes are matched as in :func:`paired_gaps`.

    Args:
        baseline_results: the episode results of the run compared against.
        results: the episode results of the other run.
        baseline: how the returned rows name the baseline run.
        match: the fields of :data:`ROW_FIELDS` two rows must share (leave out ``method`` to
            compare methods).

    Returns:
        One dict per matched row, as :func:`paired_gaps` returns them, labelled by ``results``'s row.

    Raises:
        ValueError: ``match`` is empty or names a field outside :data:`ROW_FIELDS`; a run has two
            rows that ``match`` cannot tell apart, or plays one episode twice in a row.
    """
    if isinstance(match, str) or not match:
        raise ValueError(f"match must be a non-empty sequence of row fields, got {match!r}.")
    unknown = sorted(set(match) - set(ROW_FIELDS))
    if unknown:
        raise ValueError(f"Cannot match rows by {unknown}: choose among {ROW_FIELDS}.")

    def matched(spec: dict) -> tuple:
        return tuple(spec.get(f) for f in match)

    def index(run: list[dict], name: str) -> dict:
        rows: dict[tuple, set] = {}
        for r in run:
            rows.setdefault(matched(r["spec"]), set()).add(_row_key(r["spec"]))
        for key, full in rows.items():
            if len(full) > 1:
                labels = sorted(row_label(dict(zip(ROW_FIELDS, k))) for k in full)
                raise ValueError(f"The {name} has rows {labels} that the fields {tuple(match)} do not tell "
                                 f"apart: compare runs with one row per {tuple(match)}, or match by more fields.")
        return _successes(run, matched, lambda episode: f"The {name} played episode {episode} twice in one row.")

    base, other = index(baseline_results, "baseline run"), index(results, "compared run")
    labels = {matched(r["spec"]): row_label(r["spec"]) for r in results}
    return [_gap(labels[key], baseline, base[key], episodes)
            for key, episodes in other.items() if key in base and set(episodes) & set(base[key])]


def _row_key(spec: dict) -> tuple:
    return tuple(spec.get(f) for f in ROW_FIELDS)


def _successes(results: list[dict], key, repeated) -> dict[tuple, dict[tuple, float]]:
    """``key(spec) -> {episode: success}``; an episode met twice under one key raises ``repeated(episode)``."""
    out: dict = {}
    for r in results:
        episode = tuple(r["spec"].get(f) for f in PAIR_FIELDS)
        row = out.setdefault(key(r["spec"]), {})
        if episode in row:
            raise ValueError(repeated(dict(zip(PAIR_FIELDS, episode))))
        row[episode] = float(r["success"])
    return out


def _gap(label: str, baseline: str, base: dict[tuple, float], episodes: dict[tuple, float]) -> dict:
    d = np.asarray([success - base[e] for e, success in episodes.items() if e in base])
    return {"label": label, "baseline": baseline, "pairs": len(d), "gap": float(d.mean()),
            "stderr": float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else None}


def format_gaps(gaps: list[dict], bullet: str = "") -> str:
    """One line per row: its gap to the baseline in points, with the paired standard error."""
    lines = []
    for g in gaps:
        error = "n/a" if g["stderr"] is None else f"{100 * g['stderr']:.1f}"
        lines.append(f"{bullet}{g['label']} - {g['baseline']}: {100 * g['gap']:+.1f} points, paired standard "
                     f"error {error} ({g['pairs']} episodes)\n")
    return "".join(lines)


def summary_text(rows: list[dict], gaps: list[dict], tasks: list[str]) -> str:
    """The text table followed by each row's paired gap (:func:`paired_gaps`): what ``table.txt`` holds."""
    return format_table(rows, tasks) + "\n" + format_gaps(gaps)


def _short_commits(commits: str) -> str:
    """``"<40-hex sha>[+dirty], ..."`` -> 12-character shas (``"unknown"`` stays)."""
    return ", ".join(c[:12] + ("+dirty" if c.endswith("+dirty") else "") if c != "unknown" else c
                     for c in commits.split(", "))


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _secs(x) -> str:
    return "-" if x is None else (f"{x:.3f}" if x < 10 else f"{x:.1f}")


def table_rows(rows: list[dict], tasks: list[str]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of the summary table: success % (partial %) per task and on average."""
    header = ["method", *tasks, "average", "s/action", "plan s/decision", "episodes", "commit"]
    cells = []
    for row in rows:
        line = [row["label"]]
        for t in tasks:
            s = row["tasks"].get(t)
            line.append("-" if s is None else f"{_pct(s['success'])} ({_pct(s['partial_success'])})")
        a = row["average"]
        line += [f"{_pct(a['success'])} ({_pct(a['partial_success'])})", _secs(a["time_per_action_s"]),
                 _secs(a["planning_per_decision_s"]), str(a["episodes"]),
                 _short_commits(row.get("commit", "unknown"))]
        cells.append(line)
    return header, cells


def format_table(rows: list[dict], tasks: list[str]) -> str:
    """The summary as a fixed-width text table (success % with partial success % in brackets)."""
    header, cells = table_rows(rows, tasks)
    widths = [max(len(r[i]) for r in [header, *cells]) for i in range(len(header))]
    fmt = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
    lines = [fmt(header), "  ".join("-" * w for w in widths), *map(fmt, cells)]
    return "\n".join(lines) + "\n\nsuccess % (partial success %); times are wall-clock seconds\n"


def format_markdown(rows: list[dict], tasks: list[str]) -> str:
    """The summary as a Markdown table."""
    header, cells = table_rows(rows, tasks)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(c) + " |" for c in cells]
    return "\n".join(lines) + "\n\nSuccess % (partial success %); times are wall-clock seconds.\n"


def csv_text(rows: list[dict]) -> str:
    """One CSV line per row and task (plus ``average``)."""
    buffer = io.StringIO()
    fields = ["label", *ROW_FIELDS, "task", "episodes", "success", "partial_success", "time_per_action_s",
              "time_per_decision_s", "planning_per_decision_s", "commit"]
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        for task, stats in [*row["tasks"].items(), ("average", row["average"])]:
            writer.writerow({"label": row["label"], **{f: row[f] for f in ROW_FIELDS}, "task": task, **stats,
                             "commit": row.get("commit", "unknown")})
    return buffer.getvalue()


def write_reports(out: str | os.PathLike, rows: list[dict], results: list[dict], tasks: list[str],
                  config: dict | None = None, plots: bool = True) -> dict[str, Path]:
    """Writes ``table.txt``, ``results.csv``, ``results.md``, ``results.json`` (and plots) into ``out``."""
    from .runner import _atomic_write

    out = Path(out)
    paths = {"table": out / "table.txt", "csv": out / "results.csv", "markdown": out / "results.md",
             "json": out / "results.json"}
    gaps = paired_gaps(results)
    _atomic_write(paths["table"], summary_text(rows, gaps, tasks).encode())
    _atomic_write(paths["csv"], csv_text(rows).encode())
    _atomic_write(paths["markdown"], (format_markdown(rows, tasks) + "\n" + format_gaps(gaps, bullet="- ")).encode())
    payload = {"config": config, "tasks": tasks, "rows": rows, "gaps": gaps, "episodes": results}
    _atomic_write(paths["json"], json.dumps(payload, indent=1, default=float).encode())
    if plots:
        paths.update(plot_sweeps(rows, out / "plots"))
    return paths


# ---------------------------------------------------------------------- plots
def _series(rows: list[dict], x_field: str) -> dict[str, list[tuple]]:
    """Planning rows grouped by everything but ``x_field``: label -> sorted [(x, row), ...]."""
    groups: dict[tuple, list] = {}
    for row in rows:
        if row["num_candidates"] is not None:
            groups.setdefault(tuple(row[f] for f in ROW_FIELDS if f != x_field), []).append((row[x_field], row))
    series = {}
    token = "n=*" if x_field == "num_candidates" else "l=*"  # the swept value leaves the label
    for points in groups.values():
        if len({x for x, _ in points}) > 1:
            label = " ".join(row_label({**points[0][1], x_field: "*"}).replace(token, "").split())
            while label in series:
                label += "'"
            series[label] = sorted(points, key=lambda p: p[0])
    return series


def plot_sweeps(rows: list[dict], folder: str | os.PathLike) -> dict[str, Path]:
    """PNG plots for any sweep in ``rows``: success vs n, planning time vs n, success vs horizon.

    A plot is made only when some planning method was run at more than one value; greedy
    methods in the same rows appear as dashed horizontal lines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    by_n, by_l = _series(rows, "num_candidates"), _series(rows, "horizon")
    baselines = [r for r in rows if r["num_candidates"] is None]
    made = {}
    specs = [("success_vs_n", by_n, "number of candidates n", "success", True),
             ("planning_time_vs_n", by_n, "number of candidates n", "planning_per_decision_s", False),
             ("success_vs_horizon", by_l, "horizon l", "success", True)]
    for name, series, xlabel, metric, with_baselines in specs:
        if not series:
            continue
        fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
        for label, points in series.items():
            xs = [x for x, _ in points]
            ys = [r["average"][metric] for _, r in points]
            ys = [100 * y for y in ys] if metric == "success" else ys
            (line,) = ax.plot(xs, ys, marker="o", label=label)
            if metric == "success":
                partial = [100 * r["average"]["partial_success"] for _, r in points]
                ax.plot(xs, partial, marker="x", ls=":", color=line.get_color(), label=f"{label} (partial)")
        if with_baselines:
            for r in baselines:
                ax.axhline(100 * r["average"]["success"], ls="--", lw=1, color="grey")
                ax.annotate(r["label"], (ax.get_xlim()[0], 100 * r["average"]["success"]), fontsize=7,
                            color="grey", va="bottom")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("average success / partial (%)" if metric == "success" else "planning time per decision (s)")
        if metric == "success":
            ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{name}.png"
        tmp = folder / f".{name}.tmp{os.getpid()}.png"
        fig.savefig(tmp)
        plt.close(fig)
        os.replace(tmp, path)
        made[name] = path
    return made


# ---------------------------------------------------------------------- comparing two runs
def load_run_results(path: str | os.PathLike) -> list[dict]:
    """The episode results of a ``sitcom-eval`` run: its ``results.json``, or the folder holding it."""
    path = Path(path)
    file = path / "results.json" if path.is_dir() else path
    if not file.is_file():
        raise FileNotFoundError(f"No sitcom-eval results at {file} (pass a run's --out folder or its results.json).")
    try:
        episodes = json.loads(file.read_text())["episodes"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"{file} is not a sitcom-eval results.json (no 'episodes' list): {err!r}.") from None
    return episodes


def main(argv=None) -> int:
    """``python -m sitcom_gym.eval.report BASELINE_RUN RUN``: every row of RUN minus the same row of
    BASELINE_RUN, episode by episode, with the paired standard error."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m sitcom_gym.eval.report", description=main.__doc__)
    parser.add_argument("baseline_run", help="a sitcom-eval --out folder (or its results.json) to compare against")
    parser.add_argument("run", help="the sitcom-eval --out folder (or results.json) compared with it")
    parser.add_argument("--match", default=",".join(RUN_PAIR_FIELDS),
                        help="comma-separated spec fields two rows must share (default: %(default)s; "
                             "leave out method to compare e.g. EnvSim with the World Model planner)")
    args = parser.parse_args(argv)
    match = tuple(f.strip() for f in args.match.split(",") if f.strip())
    gaps = paired_run_gaps(load_run_results(args.baseline_run), load_run_results(args.run), baseline=args.baseline_run,
                           match=match)
    if not gaps:
        print(f"No row of {args.run} played an episode of the same row of {args.baseline_run}.")
        return 1
    print(format_gaps(gaps), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
