#!/usr/bin/env python3
"""Draws teacher-curves.svg: the training epochs' mean episode reward (apples − bombs −
10 × deaths, smoothed over 25 epochs) against fine-tuning steps, for runs of this folder
over the same frozen 10 M student. Usage: python3 teacher-curves.py (no arguments)."""
import csv

RUNS = [
    ("h-pre10-rel-t03-12m-s2", "seed 2, PPO (16 episodes an update)", "#888888"),
    ("h-pre10-rel-t03-b4-12m-s2", "seed 2, PPO (64 episodes an update)", "#1f77b4"),
    ("i-rel-t03-imit1-12m-s2", "seed 2, PPO + imitation", "#2a9d3a"),
    ("i-rel-t03-imit1-half-s2", "seed 2, imitation for 2.4 M, then PPO", "#f08c00"),
    ("h-pre10-rel-t03-12m-s1", "seed 1, PPO (16 episodes an update)", "#bbbbbb"),
    ("i-rel-t03-imit1-12m-s1", "seed 1, PPO + imitation", "#9467bd"),
    ("h-pre10-rel-t03-12m-s3", "seed 3, PPO (16 episodes an update)", "#e0c090"),
    ("i-rel-t03-imit1-12m-s3", "seed 3, PPO + imitation", "#8c564b"),
]
W, H, L, T, PW, PH = 720, 456, 60, 20, 620, 300
X_MAX, Y_MIN, Y_MAX = 12.0e6, -2.0, 1.0


def smooth(v, k=25):
    out, acc = [], []
    for x in v:
        acc.append(x)
        if len(acc) > k:
            acc.pop(0)
        out.append(sum(acc) / len(acc))
    return out


def px(step, r):
    return L + PW * step / X_MAX, T + PH * (Y_MAX - r) / (Y_MAX - Y_MIN)


parts = [
    f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
    '<rect width="100%" height="100%" fill="white"/>',
    f'<rect x="{L}" y="{T}" width="{PW}" height="{PH}" fill="none" stroke="#555"/>',
]
for y in [-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0]:
    _, yy = px(0, y)
    parts.append(f'<line x1="{L}" x2="{L + PW}" y1="{yy:.1f}" y2="{yy:.1f}" stroke="#eee"/>')
    parts.append(f'<text x="{L - 6}" y="{yy + 4:.1f}" text-anchor="end">{y:g}</text>')
_, y832 = px(0, 0.832)
parts.append(f'<line x1="{L}" x2="{L + PW}" y1="{y832:.1f}" y2="{y832:.1f}" stroke="#d62728" stroke-dasharray="4 3"/>')
parts.append(f'<text x="{L + PW - 4}" y="{y832 - 4:.1f}" text-anchor="end" fill="#d62728">paper HGR average 0.832</text>')
for m in range(0, 13, 2):
    xx, _ = px(m * 1e6, Y_MIN)
    parts.append(f'<text x="{xx:.1f}" y="{T + PH + 16}" text-anchor="middle">{m} M</text>')
parts.append(f'<text x="{L + PW / 2}" y="{T + PH + 32}" text-anchor="middle">fine-tuning steps (the student frozen)</text>')
parts.append(f'<text x="14" y="{T + PH / 2}" transform="rotate(-90 14 {T + PH / 2})" text-anchor="middle">epoch reward (25-epoch mean)</text>')
for i, (run, label, colour) in enumerate(RUNS):
    rows = list(csv.DictReader(open(f"{run}/metrics.csv")))
    steps = [float(r["global_step"]) for r in rows]
    rew = smooth([float(r["charts/episode_reward"]) for r in rows])
    pts = " ".join("%.1f,%.1f" % px(s, max(Y_MIN, min(Y_MAX, r))) for s, r in zip(steps, rew))
    parts.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.6" points="{pts}"/>')
    ly = T + PH + 50 + 14 * (i // 2)
    lx = L + (i % 2) * 330
    parts.append(f'<line x1="{lx}" x2="{lx + 20}" y1="{ly - 4}" y2="{ly - 4}" stroke="{colour}" stroke-width="2"/>')
    parts.append(f'<text x="{lx + 26}" y="{ly}">{label}</text>')
parts.append("</svg>")
open("teacher-curves.svg", "w").write("\n".join(parts) + "\n")
