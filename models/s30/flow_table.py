#!/usr/bin/env python3
"""Session 30: one Markdown table of models/s30/flow_sweep.sh's folders WORK/w<W>_l<L>_s<S>[_fb<F>][_n].

    models/s30/flow_table.py WORK

One row per window and method (shipped, SIFT, ORB): the validation figures that the
refinement can move (match precision, pose AUC, the demo's inlier ratio and mean error)."""
import json
import pathlib
import re
import sys


def load(p):
    return json.loads(p.read_text()) if p.exists() else {}


def fmt(row, keys, f="{:.1f}"):
    if not row:
        return "-"
    return " / ".join("-" if row.get(k) is None else f.format(row[k]) for k in keys)


def main():
    work = pathlib.Path(sys.argv[1])
    pat = re.compile(r"w(\d+)_l(\d+)_s([\d.]+)(?:_fb([\d.]+))?(_n)?")
    dirs = sorted((d for d in work.glob("w*") if pat.fullmatch(d.name)),
                  key=lambda d: tuple(float(bool(x)) if x == "_n" or x is None and i == 4 else
                                      float(x or 0)
                                      for i, x in enumerate(pat.fullmatch(d.name).groups())))
    print("| --flow-window / levels / max shift / fb max [/ --flow-normalize] | method | gen. pairs AUC@5 / @10 / @20 | gen. pairs match prec@3 (%) "
          "| slambook2 AUC@10 | rig AUC@5 / @10 / @20 | aloe prec@1 / @3 (%) "
          "| demo bridge: inliers / mean error (px) | demo dragonfly |")
    print("|---:|---|---|---:|---:|---|---|---|---|")
    for d in dirs:
        st = d / "val_eval" / "stage1"
        sums = {k: load(st / k / "summary.json") for k in ("scenes", "slambook2", "rig", "aloe")}
        demo = load(st / "demo_shipped" / "summary.json").get("results", [])
        for m in ("shipped", "sift", "orb"):
            def pair(name):
                for r in demo:
                    if r["pair"].lower().startswith(name) and \
                            (r["method"] == "sift") == (m == "sift") and m != "orb":
                        return f"{r['inlier_ratio']:.3f} / {r['mean_error_px']:.2f}"
                return "-"
            w, l, sh, fb, n = pat.fullmatch(d.name).groups()
            label = "off" if w == "0" else f"{w} / {l} / {sh} / {fb or 0}" + (" / norm" if n else "")
            print(f"| {label} | {m} | {fmt(sums['scenes'].get(m), ('auc@5', 'auc@10', 'auc@20'))} "
                  f"| {fmt(sums['scenes'].get(m), ('match_precision',))} "
                  f"| {fmt(sums['slambook2'].get(m), ('auc@10',))} "
                  f"| {fmt(sums['rig'].get(m), ('auc@5', 'auc@10', 'auc@20'))} "
                  f"| {fmt(sums['aloe'].get(m), ('prec@1px', 'prec@3px'))} "
                  f"| {pair('bridge')} | {pair('dragonfly')} |")


if __name__ == "__main__":
    main()
