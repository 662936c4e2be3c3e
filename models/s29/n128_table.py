#!/usr/bin/env python3
"""Table 6's n128 row with three seeds: seed 0's committed figures (models/s26/eval,
models/s27/eval, models/s28/eval) merged with seeds 1 and 2 from models/s29/n128.sh's WORK.
   n128_table.py REPO WORK   -> markdown on stdout
Standard deviations are over seeds (ddof 1, as `traqpoint eval seeds`); the pooled std of two
groups is sqrt(((na-1) sa^2 + (nb-1) sb^2) / (na + nb - 2))."""
import json
import math
import sys

repo, work = sys.argv[1], sys.argv[2]


def load(path):
    with open(path) as f:
        return json.load(f)


def seed_runs(summary):  # `eval seeds` summary.json -> {run: {metric: value}}
    out = {}
    for group, g in summary.items():
        if not isinstance(g, dict) or "members" not in g:
            continue
        for i, run in enumerate(g["members"]):
            for k, v in g.items():
                if isinstance(v, dict) and "values" in v:
                    out.setdefault(run, {})[k] = v["values"][i]
    return out


def scene_runs(means):  # heldout_smooth.sh scene_means.json -> {run: {metric: value}}
    return {run: dict(m) for run, m in means.items()}


sets = {  # set: (committed files, new file, kind)
    "heldout": ([f"{repo}/models/s26/eval/seeds_heldout/summary.json"],
                f"{work}/eval/seeds_heldout/summary.json", seed_runs),
    "kitti": ([f"{repo}/models/s26/eval/seeds_kitti/summary.json"],
              f"{work}/eval/seeds_kitti/summary.json", seed_runs),
    "scannet": ([f"{repo}/models/s26/eval/seeds_scannet/summary.json"],
                f"{work}/eval/seeds_scannet/summary.json", seed_runs),
    "smooth": ([f"{repo}/models/s27/eval/heldout_smooth/scene_means.json",
                f"{repo}/models/s28/eval/heldout_smooth_rows/scene_means.json"],
               f"{work}/hs/scene_means.json", scene_runs),
    "smooth14": ([f"{repo}/models/s28/eval/heldout_smooth_r14/scene_means.json",
                  f"{repo}/models/s28/eval/heldout_smooth_rows_r14/scene_means.json"],
                 f"{work}/hs_r14/scene_means.json", scene_runs),
}
columns = [("heldout", "aktl", "held-out AKTL", 2), ("heldout", "auc@10", "AUC@10", 1),
           ("heldout", "repeatability", "rep@3 (%)", 1), ("kitti", "aktl", "KITTI AKTL", 2),
           ("kitti", "ate", "KITTI ATE (m)", 2), ("scannet", "auc@10", "ScanNet AUC@10", 1),
           ("smooth", "aktl", "smooth AKTL", 2), ("smooth14", "aktl", "smooth AKTL, R = 14", 2),
           ("smooth14", "ate", "smooth ATE (m), R = 14", 2)]


def values(set_name, group, metric):
    """Every run of the group in the committed files and the new one, each run once."""
    committed, new, kind = sets[set_name]
    runs = {}
    for path in committed + [new]:
        runs.update(kind(load(path)))
    return [m[metric] for run, m in sorted(runs.items())
            if (run == group or run.rsplit("_s", 1)[0] == group) and metric in m]


def stats(v):
    m = sum(v) / len(v)
    s = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    return m, s


rows = ["full", "no_rl", "n128"]
print("| variant | " + " | ".join(c[2] for c in columns) + " |")
print("|---|" + "---:|" * len(columns))
table = {}
for group in rows:
    label = f"{group} ({len(values('heldout', group, 'aktl'))} seeds)"
    cells = []
    for set_name, metric, _, digits in columns:
        v = values(set_name, group, metric)
        table[(group, set_name, metric)] = v
        m, s = stats(v)
        cells.append(f"{m:.{digits}f} ± {s:.{digits}f}" if len(v) > 1 else f"{m:.{digits}f}")
    print(f"| {label} | " + " | ".join(cells) + " |")
cells = []
for set_name, metric, _, digits in columns:
    v = values(set_name, "n128", metric)
    cells.append(" / ".join(f"{x:.{digits}f}" for x in v))
print("| n128 seeds 0 / 1 / 2 | " + " | ".join(cells) + " |")
for base in ("sift", "orb"):
    cells = []
    for set_name, metric, _, digits in columns:
        v = values(set_name, base, metric)
        cells.append(f"{v[0]:.{digits}f}" if v else "-")
    print(f"| {base.upper()} | " + " | ".join(cells) + " |")
print()
print("| n128 − b | metric | n128 | b | difference | pooled std | difference / pooled std | ratio |")
print("|---|---|---:|---:|---:|---:|---:|---:|")
for b in ("no_rl", "full"):
    for set_name, metric, name, digits in columns:
        a, c = table[("n128", set_name, metric)], table[(b, set_name, metric)]
        (ma, sa), (mc, sc) = stats(a), stats(c)
        pooled = math.sqrt(((len(a) - 1) * sa ** 2 + (len(c) - 1) * sc ** 2) / (len(a) + len(c) - 2))
        z = (ma - mc) / pooled if pooled > 0 else float("nan")
        ratio = ma / mc if mc else float("nan")
        print(f"| n128 − {b} | {name} | {ma:.{digits}f} | {mc:.{digits}f} | {ma - mc:+.{digits}f} | "
              f"{pooled:.{digits + 1}f} | {z:+.1f} | {ratio:.3f}x |")
