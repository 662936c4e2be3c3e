#!/usr/bin/env python3
"""Session 22: one Markdown table of models/s22/validate.sh's output.

    models/s22/table.py WORK NAME [NAME ...]

Reads WORK/val_eval/stage1/{scenes,slambook2,rig,aloe,demo_NAME}/summary.json (rig: since
session 23) and
WORK/ablation/summary.json: one column per NAME, then SIFT and ORB (from WORK's commands).
A NAME written OTHER_WORK:NAME is read from another validate.sh folder."""
import json
import pathlib
import sys


def load(p):
    return json.loads(p.read_text()) if p.exists() else {}


class Column:
    def __init__(self, work, name, demo_name):
        st = work / "val_eval" / "stage1"
        self.name = name
        self.sums = {k: load(st / k / "summary.json").get(name, {})
                     for k in ("scenes", "slambook2", "rig", "aloe")}
        self.sums["ablation"] = load(work / "ablation" / "summary.json").get(name, {})
        # The demo folder of a model holds SIFT's row too; SIFT's column reads the first one.
        self.demo = load(st / f"demo_{demo_name}" / "summary.json").get("results", [])

    def get(self, part, keys, f="{:.1f}"):
        row = self.sums[part]
        if not row:
            return "-"
        return " / ".join("-" if row.get(k) is None else f.format(row[k]) for k in keys)

    def demo_pair(self, pair):
        if self.name == "orb":
            return "-"
        for r in self.demo:
            if r["pair"].lower().startswith(pair) and (r["method"] == "sift") == (self.name == "sift"):
                return f"{r['inlier_ratio']:.3f} / {r['mean_error_px']:.2f}"
        return "-"


def parse_spec(work, arg):
    """NAME -> (work, NAME); OTHER_WORK:NAME -> (OTHER_WORK, NAME)."""
    if ":" not in arg:
        return work, arg
    other, name = arg.rsplit(":", 1)
    return pathlib.Path(other), name


def main():
    work = pathlib.Path(sys.argv[1])
    specs = [parse_spec(work, a) for a in sys.argv[2:]]
    cols = [Column(w, n, n) for w, n in specs]
    cols += [Column(work, b, specs[0][1]) for b in ("sift", "orb")]
    rows = [
        ("gen. pairs AUC@5 / @10 / @20", lambda c: c.get("scenes", ("auc@5", "auc@10", "auc@20"))),
        ("gen. pairs rep@3 / match prec@3 (%)",
         lambda c: c.get("scenes", ("repeatability", "match_precision"))),
        ("gen. pairs localisation error (px, repeated within 3 px)",
         lambda c: c.get("scenes", ("localization_error_px",), "{:.2f}")),
        ("slambook2 AUC@10", lambda c: c.get("slambook2", ("auc@10",))),
        ("rig AUC@5 / @10 / @20", lambda c: c.get("rig", ("auc@5", "auc@10", "auc@20"))),
        ("aloe prec@1 / @3 (%)", lambda c: c.get("aloe", ("prec@1px", "prec@3px"))),
        ("aloe repeat@1 / @3 (%)", lambda c: c.get("aloe", ("repeat@1px", "repeat@3px"))),
        ("aloe 1-3 px misses with no partner (%)", lambda c: c.get("aloe", ("near_miss_no_partner",))),
        ("aloe oracle prec@1 / @3 (%)", lambda c: c.get("aloe", ("oracle_prec@1px", "oracle_prec@3px"))),
        ("val640 AKTL / ATE (m)", lambda c: c.get("ablation", ("aktl", "ate"), "{:.2f}")),
        ("demo bridge: inlier ratio / mean error (px)", lambda c: c.demo_pair("bridge")),
        ("demo dragonfly: inlier ratio / mean error (px)", lambda c: c.demo_pair("dragonfly")),
    ]
    label = {"sift": "SIFT", "orb": "ORB"}
    print("| validation | " + " | ".join(label.get(c.name, c.name) for c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    for text, get in rows:
        print(f"| {text} | " + " | ".join(get(c) for c in cols) + " |")


if __name__ == "__main__":
    main()
