#!/usr/bin/env python3
"""Session 21: one Markdown table of the validation runs of models/s21/nms.sh.

    models/s21/table.py WORK [MODEL_NAME ...]

Reads WORK/r*/val_eval/stage1/{scenes,slambook2,aloe,demo_NAME}/summary.json and
WORK/r*/ablation/summary.json; one column per (model, radius), then SIFT (radius-free)."""
import json
import pathlib
import sys


def load(p):
    p = pathlib.Path(p)
    return json.loads(p.read_text()) if p.exists() else None


def main():
    work = pathlib.Path(sys.argv[1])
    names = sys.argv[2:] or ["shipped"]
    radii = sorted(int(d.name[1:]) for d in work.glob("r*") if d.name[1:].isdigit())
    cols = [(n, r) for n in names for r in radii] + [("sift", radii[0])]
    rows = {}

    def put(row, col, value, fmt="{:.1f}"):
        rows.setdefault(row, {})[col] = "-" if value is None else fmt.format(value)

    for name, r in cols:
        st = work / f"r{r}" / "val_eval" / "stage1"
        col = (name, r)
        sc, sl, al = (load(st / k / "summary.json") for k in ("scenes", "slambook2", "aloe"))
        abl = load(work / f"r{r}" / "ablation" / "summary.json")
        demo = load(st / f"demo_{names[0] if name == 'sift' else name}" / "summary.json")
        g = lambda s, k: s[name][k] if s and name in s else None
        put("gen. pairs AUC@5", col, g(sc, "auc@5"))
        put("gen. pairs AUC@10", col, g(sc, "auc@10"))
        put("gen. pairs AUC@20", col, g(sc, "auc@20"))
        put("gen. pairs rep@3 (%)", col, g(sc, "repeatability"))
        put("gen. pairs match prec@3 (%)", col, g(sc, "match_precision"))
        put("gen. pairs loc. error (px)", col, g(sc, "localization_error_px"), "{:.2f}")
        put("gen. pairs keypoints", col, g(sc, "num_keypoints"), "{:.0f}")
        put("slambook2 AUC@10", col, g(sl, "auc@10"))
        put("aloe prec@1 (%)", col, g(al, "prec@1px"))
        put("aloe prec@3 (%)", col, g(al, "prec@3px"))
        put("aloe matches", col, g(al, "num_matches"), "{:.0f}")
        a = abl.get(name) if abl else None
        put("val640 AKTL", col, a and a.get("aktl"), "{:.2f}")
        put("val640 ATE (m)", col, a and a.get("ate"), "{:.2f}")
        if demo:
            for res in demo["results"]:
                is_sift = res["method"] == "sift"
                if is_sift != (name == "sift"):
                    continue
                pair = res["pair"].split("_")[0].lower()
                put(f"demo {pair} inlier ratio", col, res["inlier_ratio"], "{:.3f}")
                put(f"demo {pair} mean error (px)", col, res["mean_error_px"], "{:.2f}")
                put(f"demo {pair} matches", col, res["matches"], "{:.0f}")
    header = ["validation"] + [("SIFT" if n == "sift" else f"{n} r{r}") for n, r in cols]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row, vals in rows.items():
        print("| " + " | ".join([row] + [vals.get(c, "-") for c in cols]) + " |")


if __name__ == "__main__":
    main()
