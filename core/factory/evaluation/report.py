"""``docs/benchmark/``: the benchmark's results (``benchmark.run_benchmark``) written as a
markdown report with the paper's numbers beside ours, the commands, the weights'
hashes, the machine and its times, PNG charts, and ``results.json``."""

from __future__ import annotations

import json
import math
from pathlib import Path

from core.factory.pictures.charts import bar_chart, line_chart

# The paper's headline table (Kulkarni et al., as quoted in DESIGN.md; its own data).
# Columns: foot skate, %D2O<=2cm, D2O p95 (m), skel. dist (m, sum over joints), contact IoU, %pen<=2cm.
PAPER = {
    "sit": {"NIFTY": (0.47, 99.6, 0.00, 0.54, 0.54, 65.0), "Cond. MDM": (0.36, 37.9, 1.06, 2.81, 0.04, 50.5)},
    "lift": {"NIFTY": (0.34, 77.7, 0.05, 0.42, 0.17, 68.5), "Cond. MDM": (0.28, 36.3, 1.14, 2.58, 0.02, 46.2)},
}
PAPER_KEYS = ("foot_skate", "pct_d2o_within_2cm", "d2o_p95_m", "skeleton_distance_sum_m", "contact_iou",
              "pct_penetration_sum_within_2cm")

MAIN_COLUMNS = (
    ("foot skate (cm/frame)", "foot_skate", 2), ("%D2O <= 2 cm", "pct_d2o_within_2cm", 1),
    ("D2O p95 (m)", "d2o_p95_m", 3), ("skel. dist, sum (m)", "skeleton_distance_sum_m", 2),
    ("% skel. dist <= 25 cm", "pct_skeleton_within_25cm", 1), ("contact IoU", "contact_iou", 2),
    ("%pen <= 2 cm (paper's)", "pct_penetration_sum_within_2cm", 1),
)
# ours, beside the paper's foot skate: the same formula weighted by the sole's height
SOLE_SKATE_COLUMN = ("foot skate, sole (cm/frame)", "sole_skate", 3)
EXTRA_COLUMNS = (
    ("skel. dist, mean per joint (m)", "skeleton_distance_m", 3), ("%pen <= 2 cm, deepest point (ours)",
                                                                    "pct_penetration_within_2cm", 1),
    ("reaching", "num_reaching", 0), ("% tipped", "pct_tipped", 1), ("s/scene", "seconds_per_scene", 2),
    ("% both hands on (lift)", "pct_both_hands", 1),
)


def _cell(value, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}"


def table(rows: dict[str, dict], columns, label: str = "") -> list[str]:
    lines = [f"| {label} | " + " | ".join(c[0] for c in columns) + " |",
             "|---|" + "---|" * len(columns)]
    for name, row in rows.items():
        lines.append(f"| {name} | " + " | ".join(_cell(row.get(key), d) for _, key, d in columns) + " |")
    return lines


def main_table(action: str, res: dict) -> list[str]:
    rows = {}
    for method in ("NIFTY", "Cond. VAE", "Cond. MDM"):
        if method in res["rows"]:
            rows[f"{method} (ours)"] = res["rows"][method]
        if method in PAPER[action]:
            rows[f"{method} (paper)"] = dict(zip(PAPER_KEYS, PAPER[action][method]))
        elif method == "Cond. VAE":
            rows["Cond. VAE (paper)"] = {}
    return table(rows, MAIN_COLUMNS + (SOLE_SKATE_COLUMN,) + EXTRA_COLUMNS)


def _better(a, b, higher: bool) -> bool | None:
    if a is None or b is None or (isinstance(a, float) and math.isnan(a)) or (isinstance(b, float) and math.isnan(b)):
        return None
    return a > b if higher else a < b


CLAIMS = (("reaching (%D2O <= 2 cm)", "pct_d2o_within_2cm", True),
          ("penetration (%pen <= 2 cm, paper's)", "pct_penetration_sum_within_2cm", True),
          ("skeleton distance (sum)", "skeleton_distance_sum_m", False),
          ("contact IoU", "contact_iou", True))


def against_paper(action: str, res: dict) -> list[str]:
    """Where our number and the paper's differ by more than a small margin, one line each
    with the reason we think it differs (the reasons: ``DIFFERENCES``)."""
    reasons = {
        "foot_skate": "the toe joint of a finished motion stands over the planted sole; the sole column beside "
                      "it counts the feet on the floor (below, first point)",
        "pct_d2o_within_2cm": "our ranking adds the body-surface contact penalty and the approach's collisions to the "
                              "field's energy, and the motion is finished on its seat (README, 'Ranking the "
                              "candidates'); our scenes are library objects 1-5 m in front of the person",
        "d2o_p95_m": "our scenes start 1-5 m away, mostly in front: the unguided model walks to the object and stops "
                     "short of it (centimetres to decimetres), where the paper's far starts leave it metres away",
        "skeleton_distance_sum_m": "our anchors sit on objects fitted under CMU poses, not on the test objects "
                                   "(below, second point)",
        "contact_iou": "contacts within 2 cm, the anchor's body placed on the test object (below, third point)",
        "pct_penetration_sum_within_2cm": "the penetration is over the motions that reach the object only; our "
                                          "ranking penalises the approach's collisions; our N_A is fixed per action "
                                          "(below, fourth point)",
        ("Cond. MDM", "pct_d2o_within_2cm"): "one unguided sample, no ranking: what the denoiser learned from our "
                                             "synthetic data decides it (a lift's hands must land within 2 cm of a "
                                             "small box); we changed nothing in this row's path but the data",
        ("Cond. MDM", "pct_penetration_sum_within_2cm"): "one unguided sample, so no ranking is involved; the share "
                                                         "is over the motions that reach the object only, and those "
                                                         "that reach walked up to it cleanly; our N_A is fixed per "
                                                         "action (below, fourth point)",
    }
    margins = {"foot_skate": 0.1, "pct_d2o_within_2cm": 10.0, "d2o_p95_m": 0.1, "skeleton_distance_sum_m": 0.3,
               "contact_iou": 0.1, "pct_penetration_sum_within_2cm": 10.0}
    lines = []
    for method, values in PAPER[action].items():
        ours = res["rows"].get(method)
        if ours is None:
            continue
        for key, paper in zip(PAPER_KEYS, values):
            value = ours.get(key)
            if value is None or abs(value - paper) <= margins[key]:
                continue
            n = ours.get("num_reaching")
            few = (f" (over only {n} reaching motions)" if key == "pct_penetration_sum_within_2cm" and n is not None
                   and n < 20 else "")
            label = next(c[0] for c in MAIN_COLUMNS if c[1] == key)
            lines.append(f"- {action}, {method}, {label}: ours {_cell(value, 2)}, the paper's {_cell(paper, 2)}{few}: "
                         f"{reasons.get((method, key), reasons[key])}.")
    return lines


def claims(action: str, res: dict) -> list[str]:
    """Does NIFTY beat each baseline on the paper's claims? One line per claim."""
    lines = []
    nifty = res["rows"]["NIFTY"]
    for base in ("Cond. VAE", "Cond. MDM"):
        if base not in res["rows"]:
            continue
        for text, key, higher in CLAIMS:
            verdict = _better(nifty.get(key), res["rows"][base].get(key), higher)
            if verdict is False and nifty.get(key) == res["rows"][base].get(key):
                verdict = "tie"
            mark = {True: "yes", False: "**no**", None: "n/a", "tie": "tied"}[verdict]
            why = ""
            if verdict is False and key == "pct_penetration_sum_within_2cm":
                n_nifty, n_base = nifty.get("num_reaching"), res["rows"][base].get("num_reaching")
                why = (f": the shares are over the motions that reach the object, {n_nifty} of NIFTY's against "
                       f"{n_base} of {base}'s; the baseline's few are the ones that walked up to it cleanly")
            lines.append(f"- {action}: NIFTY ahead of {base} on {text}: {mark} "
                         f"({_cell(nifty.get(key), 3)} against {_cell(res['rows'][base].get(key), 3)}){why}")
    return lines


def charts(out: Path, action: str, res: dict) -> list[str]:
    """The PNGs of one action; returns their markdown lines."""
    names = []
    curves = res["curves"]
    line_chart(out / f"penetration_vs_na_{action}.png", f"{action}: % pen <= 2 cm (paper's) against N_A",
               {f"{m} (n={c['num_reaching']})": (c["n_a"], c["pct_within_2cm"]) for m, c in curves.items()},
               "N_A (approach frames of 150)", "% of reaching motions", (0.0, 100.0))
    names.append(f"penetration_vs_na_{action}.png")
    line_chart(out / f"penetration_mean_vs_na_{action}.png", f"{action}: mean penetration (paper's, cm) against N_A",
               {m: (c["n_a"], [None if v is None else 100.0 * v for v in c["mean_penetration_m"]])
                for m, c in curves.items()}, "N_A (approach frames of 150)", "cm (summed depth / frame)")
    names.append(f"penetration_mean_vs_na_{action}.png")
    kinds = sorted({k for per in res["per_kind"].values() for k in per})
    for key, what in (("pct_d2o_within_2cm", "%D2O <= 2 cm"), ("pct_penetration_sum_within_2cm", "%pen <= 2 cm")):
        bar_chart(out / f"per_object_{key}_{action}.png", f"{action}: {what} per object kind", kinds,
                  {m: [per.get(k, {}).get(key) for k in kinds] for m, per in res["per_kind"].items()}, "%",
                  (0.0, 100.0))
        names.append(f"per_object_{key}_{action}.png")
    if res["samples"]:
        ns = sorted(int(n) for n in res["samples"])
        line_chart(out / f"samples_{action}.png", f"{action}: NIFTY best of n candidates",
                   {"%D2O <= 2 cm": (ns, [res["samples"][str(n)]["pct_d2o_within_2cm"] for n in ns]),
                    "%pen <= 2 cm (paper's)": (ns, [res["samples"][str(n)]["pct_penetration_sum_within_2cm"]
                                                     for n in ns]),
                    "contact IoU x 100": (ns, [None if res["samples"][str(n)]["contact_iou"] is None else
                                               100 * res["samples"][str(n)]["contact_iou"] for n in ns])},
                   "candidates n", "%", (0.0, 100.0))
        names.append(f"samples_{action}.png")
    return [f"![{n}]({n})" for n in names]


DIFFERENCES = """\
Why our numbers differ from the paper's where they do (what we think, and what we measured):

* **Foot skating (the paper's column) reads about 0.** The paper's foot skating is
  measured on the right toe joint. Every motion of the generation path is finished
  (`core/generate/feet.py`: soles on the floor, planted feet held by leg IK), and on a
  finished motion our body's toe joint stands about 3 cm over a planted sole, above the
  metric's 2.5 cm height scale, so it hardly ever counts as planted. The column beside
  it, "foot skate, sole", is the same formula weighted by the height of the right foot's
  lowest sole point (the body skinned): it counts the steps where the foot is on the
  floor, and it is the one that separates the methods. The keyed character's skating,
  against real CMU clips through the same keying, is `tools/eval_keyed.py` (README,
  issue 15).
* **Skeleton distances are larger than the paper's** (metres summed over 22 joints). The
  anchors are the 59 sit / 44 lift CMU anchor poses (with mirror images) in the frames of
  the objects *fitted under them*; the test objects are library objects of other sizes
  and shapes (a 40 cm stool against a 75 cm bar stool), so even a perfect sit on a test
  seat is centimetres to decimetres away from every anchor at every joint. The paper's
  BEHAVE anchors were captured on its test objects. This also makes "% within 25 cm"
  (25 cm summed over 22 joints: about 1.1 cm per joint) close to 0 for every method.
* **Contact IoU** counts a body vertex as in contact within 2 cm of the object's surface
  (a pose resting on a seat has no vertex strictly inside it); the anchor's contacts are
  taken with the anchor's body placed on the *test* object, so an anchor fitted on a
  lower seat touches it less. Lower than the paper's for the same reason as the skeleton
  distance.
* **Penetration (paper's)**: our N_A is per action, the median CMU interaction duration
  before the anchor (sit 120, lift 124 of 150 frames; `core/factory/metrics/approach.py`),
  not a per-motion segmentation; the paper's appendix, as far as we could find, was not
  available to us, so the curves against N_A show how much the choice matters. The
  motions that never reach the object are left out (the paper's rule), so a baseline
  that reaches rarely is scored on few motions (the "reaching" column).
* **The scenes** are library objects (no held-out dataset ships), with the person's
  default start pose, 1-5 m away; the paper's test scenes are its own held-out objects.
  Scenes from held-out anchors are not drawn: the shipped `anchors.npz` is the metrics'
  reference (all anchors), and `python -m core eval --data DATA/val` scores a grown
  dataset's held-out split where one is on disk.
* **Fewer scenes than the paper's 500** where the header says so (a CPU budget): at 60
  scenes one motion is 1.7 points of a percentage.
* **The Cond. VAE** is ours (`core/weights/<action>/MODEL_CARD_cvae.md`): 1.4 M
  parameters, 2,000 steps on 8-11 thousand grown motions; its KL is small (the lift
  posterior collapsed), so it behaves as a conditional regressor of the mean motion. The
  paper's Cond. VAE numbers are not quoted in DESIGN.md.
"""


def write_report(results: dict, out: str | Path, command: str) -> Path:
    """Write ``report.md``, ``results.json`` and the charts into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1, sort_keys=True, default=str) + "\n")
    m = results["machine"]
    cfg = results["config"]
    lines = ["# NIFTY for Blender: the paper's tables, reproduced", "",
             f"Generated by `{command}` on {results['started']}: {results['seconds'] / 60:.1f} min in all on "
             f"{m['cpu']} ({m['cpu_count']} cores, load average at start {m['load_average_at_start']}; "
             f"{m['platform']}, Python {m['python']}, torch {m['torch']}, {m['torch_threads']} torch threads)."
             + (f" {results['run_note']}" if results.get("run_note") else ""), "",
             f"{cfg['scenes']} library scenes per action (the paper: 500; `--scenes` sets it), seed {cfg['seed']}, "
             f"NIFTY with {cfg['samples']} candidates, every motion through the generation path the add-on runs "
             "(`core/generate/path.py`) and finished as the add-on keys it; Cond. VAE and Cond. MDM one sample each.",
             "Regenerate all of it (500 scenes per action and the ablations that need retraining): "
             "`python -m core benchmark --retrain --retrain-data DIR`; this file: "
             f"`{command}`.", ""]
    order = [a for a in cfg["actions"] if a in results["actions"]]  # (results.json sorts its keys)
    for action in order:
        res = results["actions"][action]
        secs = ", ".join(f"{k} {v / 60:.1f} min" for k, v in res["seconds"].items())
        lines += [f"## {action}", "",
                  f"{res['scenes']} scenes (start {res['start_distance_m'][0]}-{res['start_distance_m'][1]} m from the "
                  f"object), {res['anchors']} shipped anchors (`{Path(res['weights']).name}/anchors.npz`), "
                  f"N_A = {res['n_a']} of 150 frames. Times: {secs}.", "",
                  "### Table 1: NIFTY against the baselines (ours beside the paper's)", ""]
        lines += main_table(action, res)
        lines += ["", "The paper's Cond. VAE row is not quoted in DESIGN.md, so it is left blank. Extra "
                  "columns (ours): skeleton distance as the mean per joint, penetration as the deepest object "
                  "point, how many motions reach the object (the penetration columns are over those), % tipped "
                  "over, seconds per scene, and for a lift the share with both wrists within 5 cm of the object "
                  "from opposite sides or on a handle (`core/factory/metrics/hands.py`).", "", "What the paper claims, on our numbers:", ""]
        lines += claims(action, res)
        lines += ["", "(A tie at 100% means every reaching motion of both is within 2 cm; the baseline's share is "
                  "over the few motions that reach the object at all: the \"reaching\" column.)"]
        if res["samples"]:
            lines += ["", "### Number of samples (NIFTY, best of the first n candidates by its ranking)", ""]
            by_n = sorted(res["samples"].items(), key=lambda item: int(item[0]))  # (results.json sorts "10" before "2")
            lines += table({f"n = {n}": row for n, row in by_n}, MAIN_COLUMNS + (SOLE_SKATE_COLUMN,) + EXTRA_COLUMNS[:2])
        if res["ablations"]:
            lines += ["", "### Field ablations (shipped weights; the learned field replaced, the same scenes)", ""]
            lines += table(res["ablations"], MAIN_COLUMNS + (SOLE_SKATE_COLUMN,) + EXTRA_COLUMNS[:2])
        lines += ["", "### Per object kind", ""]
        for method, per in res["per_kind"].items():
            lines += [f"{method}:", ""]
            lines += table({f"{k} (n={row['n']})": row for k, row in per.items()},
                           MAIN_COLUMNS[1:] + (SOLE_SKATE_COLUMN,) + EXTRA_COLUMNS[1:3] + EXTRA_COLUMNS[-1:])
            lines += [""]
        lines += ["### Penetration against N_A (the appendix's curves)", "",
                  "The paper's penetration of the motions that reach the object, for each N_A (frames of the "
                  "150 counted as the approach):", ""]
        curve_rows = {}
        for method, c in res["curves"].items():
            curve_rows[f"{method} % <= 2 cm (n={c['num_reaching']})"] = {str(n): v for n, v in zip(c["n_a"], c["pct_within_2cm"])}
            curve_rows[f"{method} mean (cm)"] = {str(n): None if v is None else 100 * v
                                                 for n, v in zip(c["n_a"], c["mean_penetration_m"])}
        n_as = next(iter(res["curves"].values()))["n_a"]
        lines += table(curve_rows, tuple((f"N_A={n}", str(n), 1) for n in n_as))
        lines += [""] + charts(out, action, res) + [""]
        lines += ["Weights (sha256, `hashes.json`):", ""]
        lines += [f"- `{name}`: `{digest}`" for name, digest in sorted(res["hashes"].items())]
        lines += [""]
    lines += ["## Where we differ from the paper", "", "Our numbers against the paper's (DESIGN.md), where they differ:", ""]
    for action in order:
        lines += against_paper(action, results["actions"][action])
    lines += ["", DIFFERENCES]
    if results.get("retrain"):
        from core.factory.evaluation.retrain import markdown as retrain_markdown

        lines += ["## Ablations that need retraining", "",
                  f"`{results.get('retrain_command', command)}` ({results['retrain'].get('seconds', 0) / 60:.1f} min):",
                  "", retrain_markdown(results["retrain"]), ""]
    else:
        lines += ["## Ablations that need retraining", "",
                  "Not run in this report (`python -m core benchmark --retrain` scripts them; see "
                  "`core/factory/evaluation/retrain.py`).", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
