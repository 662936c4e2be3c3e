#!/usr/bin/env python3
"""Session 22: the rotation/translation error (deg) of every slambook2 validation pair, one row
per model, from validate.sh's `eval pose` results (WORK/val_eval/stage1/slambook2/NAME/results.json).

    models/s22/slambook2_pairs.py WORK NAME [NAME ...]     (OTHER_WORK:NAME as in table.py)
"""
import json
import pathlib
import sys


def main():
    work = pathlib.Path(sys.argv[1])
    rows = []
    for arg in sys.argv[2:]:
        w, name = (pathlib.Path(arg.rsplit(":", 1)[0]), arg.rsplit(":", 1)[1]) if ":" in arg else (work, arg)
        items = json.loads((w / "val_eval/stage1/slambook2" / name / "results.json").read_text())["items"]
        rows.append((name, [it["error_deg"] for it in items]))
    n = len(rows[0][1])
    print("| model | " + " | ".join(f"pair {i + 1}" for i in range(n)) + " | under 5 deg |")
    print("|---|" + "---|" * (n + 1))
    for name, errs in rows:
        print(f"| {name} | " + " | ".join(f"{e:.1f}" for e in errs) + f" | {sum(e < 5 for e in errs)} |")


if __name__ == "__main__":
    main()
