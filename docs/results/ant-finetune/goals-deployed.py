#!/usr/bin/env python3
"""Draws goals-deployed.svg: the deployed reward (100 unseen episodes, each run's
eval.txt) of the teacher over frozen 10 M students at 4.8 M steps of fine-tuning (12 M
for the last setting), one dot a seed and a bar at the mean: PPO alone, the teacher's γ
0.9, its initial log-std −1, a teacher blind to the ant's velocities and contact forces,
x-y subgoals, both (prototype builds), and both as `hgr.teacher_goals = "xy"` with
`hgr.teacher_inputs = "pose_and_sensors"` on main; then x-y subgoals at 12 M (the
prototype, seeds 1–2) and main's pair at 12 M. Usage: python3 goals-deployed.py (no
arguments)."""
import os
import re

SETTINGS = [
    ("h-pre10-rel-t03", "PPO alone"),
    ("k-rel-t03-g09", "γ 0.9"),
    ("k-rel-t03-lstd1", "log-std −1"),
    ("m-mask-rel-t03", "blind"),
    ("x-xy-t03", "x-y"),
    ("y-xym-t03", "x-y, blind"),
    ("z-xy-pose-t03", "x-y, blind (main)"),
    ("x-xy-t03-12m", "x-y, 12 M"),
    ("z-xy-pose-t03-12m", "main, 12 M"),
]
SEEDS = [(1, "#1f77b4"), (2, "#2a9d3a"), (3, "#f08c00")]
W, H, L, T, PW, PH = 960, 360, 60, 20, 880, 270
Y_MIN, Y_MAX = -1.0, 1.0


def deployed(run):
    text = open(f"{run}/eval.txt").read()
    return float(re.search(r"mean reward (\S+),", text).group(1))


def py(r):
    return T + PH * (Y_MAX - r) / (Y_MAX - Y_MIN)


parts = [
    f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
    '<rect width="100%" height="100%" fill="white"/>',
    f'<rect x="{L}" y="{T}" width="{PW}" height="{PH}" fill="none" stroke="#555"/>',
]
for y in [-1.0, -0.5, 0.0, 0.5, 1.0]:
    parts.append(f'<line x1="{L}" x2="{L + PW}" y1="{py(y):.1f}" y2="{py(y):.1f}" stroke="#eee"/>')
    parts.append(f'<text x="{L - 6}" y="{py(y) + 4:.1f}" text-anchor="end">{y:g}</text>')
parts.append(f'<line x1="{L}" x2="{L + PW}" y1="{py(0.832):.1f}" y2="{py(0.832):.1f}" stroke="#d62728" stroke-dasharray="4 3"/>')
parts.append(f'<text x="{L + PW - 4}" y="{py(0.832) - 4:.1f}" text-anchor="end" fill="#d62728">paper HGR average 0.832</text>')
parts.append(f'<text x="14" y="{T + PH / 2}" transform="rotate(-90 14 {T + PH / 2})" text-anchor="middle">deployed reward (100 unseen episodes)</text>')
slot = PW / len(SETTINGS)
for i, (prefix, label) in enumerate(SETTINGS):
    cx = L + slot * (i + 0.5)
    seeds = [(s, c) for s, c in SEEDS if os.path.exists(f"{prefix}-s{s}/eval.txt")]
    values = [deployed(f"{prefix}-s{s}") for s, _ in seeds]
    parts.append(f'<text x="{cx:.1f}" y="{T + PH + 16}" text-anchor="middle">{label}</text>')
    if not values:
        continue
    mean = sum(values) / len(values)
    shown = f"{mean:.2f}".replace("-0.00", "0.00")
    parts.append(f'<line x1="{cx - 22:.1f}" x2="{cx + 22:.1f}" y1="{py(mean):.1f}" y2="{py(mean):.1f}" stroke="#333" stroke-width="2.5"/>')
    parts.append(f'<text x="{cx + 26:.1f}" y="{py(mean) + 4:.1f}" fill="#333">{shown}</text>')
    for k, ((s, colour), v) in enumerate(zip(seeds, values)):
        parts.append(f'<circle cx="{cx - 10 + 10 * k:.1f}" cy="{py(v):.1f}" r="4" fill="{colour}"/>')
for k, (s, colour) in enumerate(SEEDS):
    lx = L + 120 * k
    parts.append(f'<circle cx="{lx + 6}" cy="{T + PH + 40}" r="4" fill="{colour}"/>')
    parts.append(f'<text x="{lx + 14}" y="{T + PH + 44}">seed {s}</text>')
parts.append(f'<text x="{L + 360}" y="{T + PH + 44}">bar: mean of the seeds shown</text>')
parts.append("</svg>")
open("goals-deployed.svg", "w").write("\n".join(parts) + "\n")
