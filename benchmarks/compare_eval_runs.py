"""Compare two ``sitcom-eval`` result stores episode by episode.

A change that must not alter behaviour (a refactor, a speed-up) is checked by running the same
evaluation config before and after it into two folders and comparing them::

    python -m sitcom_gym.eval --config configs/eval_equivalence.yaml --out outputs/eval/before
    # ... change the code ...
    python -m sitcom_gym.eval --config configs/eval_equivalence.yaml --out outputs/eval/after
    python -m benchmarks.compare_eval_runs outputs/eval/before outputs/eval/after

Two episodes match when their spec, success flags, step and decision counts, return, final reward
and the SHA-1 of the executed actions are equal. Timings, commits and code hashes are ignored.
The exit code is 0 when every episode of either store is in both and matches, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

COMPARED_FIELDS = ("success", "partial_success", "ever_success", "steps", "decisions", "return", "final_reward",
                   "actions_sha1")


def load_episodes(store: str | Path) -> dict[tuple, dict]:
    """Every episode result under ``store/episodes``, keyed by (task, cell folder, seed file).

    Raises:
        FileNotFoundError: ``store`` has no ``episodes`` folder.
    """
    root = Path(store) / "episodes"
    if not root.is_dir():
        raise FileNotFoundError(f"{store} holds no sitcom-eval episodes (no folder {root}).")
    return {path.relative_to(root).parts: json.loads(path.read_text()) for path in sorted(root.rglob("seed_*.json"))}


def compare_stores(before: str | Path, after: str | Path) -> list[str]:
    """The differences between two result stores, one line each (empty when they match)."""
    old, new = load_episodes(before), load_episodes(after)
    problems = [f"only in {before}: {'/'.join(key)}" for key in sorted(old.keys() - new.keys())]
    problems += [f"only in {after}: {'/'.join(key)}" for key in sorted(new.keys() - old.keys())]
    for key in sorted(old.keys() & new.keys()):
        a, b = old[key], new[key]
        fields = [f for f in COMPARED_FIELDS if a.get(f) != b.get(f)]
        if a["spec"] != b["spec"]:
            fields.insert(0, "spec")
        if fields:
            changes = ", ".join(f"{f}: {a.get(f)!r} -> {b.get(f)!r}" for f in fields)
            problems.append(f"{'/'.join(key)}: {changes}")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", help="result store (the --out or --store folder) of the first run")
    parser.add_argument("after", help="result store of the second run")
    args = parser.parse_args(argv)
    problems = compare_stores(args.before, args.after)
    count = len(load_episodes(args.before))
    for line in problems:
        print(line)
    print(f"{count} episodes compared: {'identical' if not problems else f'{len(problems)} differences'}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
