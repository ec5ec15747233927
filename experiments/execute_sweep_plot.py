"""Success vs the number of plan actions executed before replanning, from ``sitcom-eval`` reports.

Reads the ``results.json`` of one run per ``execute`` value (``configs/eval_execute.yaml``) and
prints the success-vs-k table (average over the tasks) and writes a plot::

    python -m experiments.execute_sweep_plot outputs/eval/execute_1 outputs/eval/execute_2 \\
        outputs/eval/execute_5 outputs/eval/execute_plan --out docs/img/eval_execute.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def average_success(row: dict) -> float:
    tasks = row["tasks"].values()
    return 100.0 * sum(t["success"] for t in tasks) / len(row["tasks"])


def collect(folders: list[str]) -> dict[str, dict[str, tuple[float, int]]]:
    """method -> execute value -> (average success %, episodes)."""
    table: dict[str, dict[str, tuple[float, int]]] = {}
    for folder in folders:
        path = Path(folder) / "results.json"
        if not path.is_file():
            raise FileNotFoundError(f"No sitcom-eval report at {path}.")
        for row in json.loads(path.read_text())["rows"]:
            if row.get("execute") is None:
                continue  # methods that do not plan
            episodes = sum(t["episodes"] for t in row["tasks"].values())
            table.setdefault(row["method"], {})[str(row["execute"])] = (average_success(row), episodes)
    if not table:
        raise ValueError(f"No planning rows in {folders}.")
    return table


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", help="sitcom-eval output folders, one per execute value")
    parser.add_argument("--out", default=None, help="PNG to write")
    args = parser.parse_args(argv)
    table = collect(args.folders)
    order = sorted({k for row in table.values() for k in row}, key=lambda k: (k == "plan", int(k) if k != "plan" else 0))
    print("| method | " + " | ".join(f"k={k}" for k in order) + " |")
    print("|---|" + "---:|" * len(order))
    for method, row in table.items():
        cells = [f"{row[k][0]:.1f} ({row[k][1]})" if k in row else "-" for k in order]
        print(f"| {method} | " + " | ".join(cells) + " |")
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.2))
        for method, row in table.items():
            ks = [k for k in order if k in row]
            ax.plot(range(len(ks)), [row[k][0] for k in ks], marker="o", label=method)
        ax.set_xticks(range(len(order)), [f"k={k}" for k in order])
        ax.set_ylabel("success (%)")
        ax.set_xlabel("actions executed before replanning")
        ax.legend()
        fig.tight_layout()
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.out, dpi=120)
    return table


if __name__ == "__main__":
    main()
