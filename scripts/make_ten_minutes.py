#!/usr/bin/env python3
"""Writes benches/data/ten_minutes.toml: the memory bench's 10-minute scene.

The wearer walks a straight pavement at 1.1 m/s for 600 s. Every 12 s a
wave of three people appears around the wearer's position then: one coming
the other way in or near the lane, one crossing ahead, one walking slowly
ahead in the lane (the wearer catches up). Each is gone 12 s later, so
tracks are born and deleted all run long: what the memory bench needs.
"""
import random
import sys

random.seed(7)
speed = 1.1
duration = 600
wave = 12
out = [
    'name = "ten_minutes"',
    'intent = "Memory bench: a 10-minute walk with a wave of three people every 12 s (oncoming, crossing, slower ahead); tracks born and deleted throughout."',
    f"duration_s = {duration}",
    "",
    "[user]",
    "start = [0, 0]",
    f"path = [{{ to = [{speed * duration + 10:.1f}, 0], speed = {speed} }}]",
]
oid = 1
for k in range(duration // wave):
    t = k * wave
    xw = speed * t
    y = random.uniform(-1.2, 1.2)
    people = [
        # oncoming
        ((xw + 12, y), (xw - 20, y), 1.2, t, t + wave),
        # crossing ahead
        ((xw + 9, -6), (xw + 9, 6), 1.2, t + 2, t + wave),
        # slower, ahead in the lane
        ((xw + 5, random.uniform(-0.4, 0.4)), (xw + 5 + 0.5 * wave, 0.3), 0.5, t, t + wave),
    ]
    for (sx, sy), (tx, ty), v, a, b in people:
        out += [
            "",
            "[[objects]]",
            f"id = {oid}",
            f"start = [{sx:.2f}, {sy:.2f}]",
            f"path = [{{ to = [{tx:.2f}, {ty:.2f}], speed = {v} }}]",
            f"appear_s = {a}",
            f"vanish_s = {min(b, duration)}",
        ]
        oid += 1
path = sys.argv[1] if len(sys.argv) > 1 else "benches/data/ten_minutes.toml"
with open(path, "w") as f:
    f.write("\n".join(out) + "\n")
