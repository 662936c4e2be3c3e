#!/usr/bin/env python3
"""Session 22: one Markdown table of models/s22/validate.sh's output.

    models/s22/table.py WORK NAME [NAME ...]

Reads WORK/val_eval/stage1/{scenes,slambook2,aloe,demo_NAME}/summary.json and
WORK/ablation/summary.json: one column per NAME, then SIFT and ORB (from the same commands)."""
import json
import pathlib
import sys


def load(p):
    return json.loads(p.read_text()) if p.exists() else {}


def main():
    work = pathlib.Path(sys.argv[1])
    names = sys.argv[2:]
    st = work / "val_eval" / "stage1"
    sc, sl, al = (load(st / k / "summary.json") for k in ("scenes", "slambook2", "aloe"))
    abl = load(work / "ablation" / "summary.json")
    # Summaries key TraqPoint models by their label; the baselines by their method name.
    cols = names + ["sift", "orb"]
    rows = [
        ("gen. pairs AUC@5 / @10 / @20", lambda c: fmt3(sc, c, ("auc@5", "auc@10", "auc@20"))),
        ("gen. pairs rep@3 / match prec@3 (%)",
         lambda c: fmt3(sc, c, ("repeatability", "match_precision"))),
        ("slambook2 AUC@10", lambda c: fmt3(sl, c, ("auc@10",))),
        ("aloe prec@1 / @3 (%)", lambda c: fmt3(al, c, ("prec@1px", "prec@3px"))),
        ("aloe repeat@1 / @3 (%)", lambda c: fmt3(al, c, ("repeat@1px", "repeat@3px"))),
        ("aloe 1-3 px misses with no partner (%)", lambda c: fmt3(al, c, ("near_miss_no_partner",))),
        ("val640 AKTL / ATE (m)", lambda c: fmt3(abl, c, ("aktl", "ate"), "{:.2f}")),
    ]
    for pair in ("bridge", "dragonfly"):
        rows.append((f"demo {pair}: inlier ratio / mean error (px)",
                     lambda c, pair=pair: demo(st, names, c, pair)))
    print("| validation | " + " | ".join("SIFT" if c == "sift" else "ORB" if c == "orb" else c
                                       for c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    for label, get in rows:
        print(f"| {label} | " + " | ".join(get(c) for c in cols) + " |")


def fmt3(summary, col, keys, f="{:.1f}"):
    row = summary.get(col)
    if not row:
        return "-"
    return " / ".join("-" if row.get(k) is None else f.format(row[k]) for k in keys)


def demo(st, names, col, pair):
    if col == "orb":
        return "-"
    d = load(st / f"demo_{names[0] if col == 'sift' else col}" / "summary.json")
    for r in d.get("results", []):
        if r["pair"].lower().startswith(pair) and (r["method"] == "sift") == (col == "sift"):
            return f"{r['inlier_ratio']:.3f} / {r['mean_error_px']:.2f}"
    return "-"


if __name__ == "__main__":
    main()
