#!/usr/bin/env python3
"""Writes the README's figures from scripts/bench.sh's results (never typed by hand)."""
import json
import os
import platform
import sys

results, readme = sys.argv[1], sys.argv[2]

def unit_ms(b):
    scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
    return b["real_time"] * scale, b["cpu_time"] * scale

def fmt(ms):
    if ms >= 1000:
        return f"{ms / 1000:.2f} s"
    if ms >= 1:
        return f"{ms:.2f} ms"
    return f"{ms * 1000:.0f} µs"

rows = []
for name in sorted(os.listdir(results)):
    if not name.endswith("_bench.json"):
        continue
    data = json.load(open(os.path.join(results, name)))
    for b in data["benchmarks"]:
        if b.get("error_occurred"):
            rows.append(f"| `{name[:-5]}` | {b['run_name']} | skipped: {b.get('error_message', '')} | |")
            continue
        if b.get("aggregate_name", "median") not in ("median",) and b.get("run_type") == "aggregate":
            continue
        real, cpu = unit_ms(b)
        rows.append(f"| `{name[:-5]}` | {b['run_name']} | {fmt(real)} | {fmt(cpu)} |")

lines = ["Benchmarks (median of 3, pinned to one core; `scripts/bench.sh`):", "",
         "| program | benchmark | wall | CPU |", "|---|---|---|---|"] + rows
pop = json.load(open(os.path.join(results, "population.json")))
lines += ["", "Population of `embody database --subjects 100 --poses 38 --seed 1` against ANSUR II "
          "(mean ± s.d.; `--stats-json`):", "",
          "| measure | men, synthetic | men, ANSUR II | women, synthetic | women, ANSUR II |",
          "|---|---|---|---|---|"]
for key, label, scale, unit in [("stature_m", "stature", 100, "cm"), ("weight_kg", "weight", 1, "kg"),
                                ("chest_girth_m", "chest girth", 100, "cm"),
                                ("waist_girth_m", "waist girth", 100, "cm"),
                                ("hip_girth_m", "hip girth", 100, "cm")]:
    cells = []
    for sex in ("male", "female"):
        for source in ("synthetic", "ansur"):
            s = pop[sex][source][key]
            cells.append(f"{s['mean'] * scale:.1f} ± {s['sd'] * scale:.1f} {unit}")
    lines.append(f"| {label} | " + " | ".join(cells) + " |")
model_file = os.path.join(results, "model_eval.json")
if os.path.exists(model_file):
    ev = json.load(open(model_file))
    train = json.load(open(os.path.join(results, "train.json")))
    held = ev["held_out"]
    lines += ["", "Bilinear model variants (`embody eval model --variants --json`): mean vertex error in mm "
              "(95th percentile), tracking resolution, on the "
              f"{len(held['subjects'])} subjects held out of the default database's training "
              f"({held['training_subjects']} trained); novel poses: {len(held['novel_poses'])} "
              f"(frames of `{held['clip'] or 'no clip'}` and MakeHuman poses with fresh variation):", "",
              "| shape / pose frame / pose space | reconstruction, seen | transfer, seen | "
              "reconstruction, novel | transfer, novel |", "|---|---|---|---|---|"]
    keys = ["reconstruction_mm_seen", "transfer_mm_seen", "reconstruction_mm_novel", "transfer_mm_novel"]
    for row in ev["variants"]:
        name = row["variant"] + (" **(default)**" if row["default"] else "")
        lines.append(f"| {name} | " + " | ".join(f"{row[k]:.1f} ({p:.1f})" for k, p in zip(keys, row["p95_mm"])) + " |")
    d = ev["detail"]
    lines.append(f"| vertex offset B_rest + (A_posed − A_rest) | | {ev['offset_transfer_mm_seen']:.1f} | | "
                 f"{ev['offset_transfer_mm_novel']:.1f} ({d['offset_transfer_novel']['p95_mm']:.1f}) |")
    bio = ev["biometrics"]
    lines += ["", "Biometrics of the held-out subjects from their shape (mean absolute error):", "",
              "| way | height | weight | chest | waist | hip |", "|---|---|---|---|---|---|"]
    for way, label in [("measured", "measured on synthesize(x, rest)"), ("regressed", "linear regressor from x")]:
        b = bio.get(way)
        if b:
            lines.append(f"| {label} | {b['height_cm_mae']:.2f} cm | {b['weight_kg_mae']:.2f} kg | "
                         f"{b['chest_cm_mae']:.2f} cm | {b['waist_cm_mae']:.2f} cm | {b['hip_cm_mae']:.2f} cm |")
    lines += ["", f"Default model: synthesis {ev['synthesis_ms']:.3f} ms (a known body in a new pose; "
              f"{ev['synthesis_new_shape_ms']:.3f} ms for a new body), projection of a mesh "
              f"{ev['projection_ms']:.0f} ms, training {train['train_seconds']:.0f} s on one core "
              f"({ev['model']['parts']} parts, {ev['model']['pose_components']} pose and "
              f"{ev['model']['shape_components']} shape components)."]
lines += ["", f"Machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}."]

text = open(readme).read()
begin, end = "<!-- figures:begin -->", "<!-- figures:end -->"
if begin not in text or end not in text:
    sys.exit(f"{readme} lacks the {begin} / {end} markers")
head, rest = text.split(begin, 1)
_, tail = rest.split(end, 1)
open(readme, "w").write(head + begin + "\n" + "\n".join(lines) + "\n" + end + tail)
print(f"updated {readme}")
