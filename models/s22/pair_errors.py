#!/usr/bin/env python3
"""Session 22: the pose error (deg, max of rotation and translation angle) of every pair of the
RGB-D validation sequence, one row per model. It reads validate.sh's `eval pose` output,
WORK/val_eval/stage1/slambook2/NAME/results.json: our predictions, no data.

    models/s22/pair_errors.py WORK NAME [NAME ...]     (OTHER_WORK:NAME as in table.py)
"""
import json
import pathlib
import sys

from table import parse_spec


def main():
    work = pathlib.Path(sys.argv[1])
    rows = []
    for w, name in (parse_spec(work, a) for a in sys.argv[2:]):
        results = w / "val_eval" / "stage1" / "slambook2" / name / "results.json"
        items = json.loads(results.read_text())["items"]
        # A failed estimate is stored as null: its error is unbounded.
        rows.append((name, [float("inf") if it["error_deg"] is None else it["error_deg"] for it in items]))
    n = len(rows[0][1])
    print("| model | " + " | ".join(f"pair {i + 1}" for i in range(n)) + " | under 5 deg |")
    print("|---|" + "---|" * (n + 1))
    for name, errs in rows:
        print(f"| {name} | " + " | ".join(f"{e:.1f}" for e in errs) + f" | {sum(e < 5 for e in errs)} |")


if __name__ == "__main__":
    main()
