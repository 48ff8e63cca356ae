#!/usr/bin/python3
"""Draws one snapshot of an nscd HDF5 file: the disks, the force chains and the walls.

    /usr/bin/python3 runs/plot_snapshot.py FILE.h5 [-o OUT.png] [--index N]

Force chains as in the insets of the thesis's Fig. 9.1: one segment per contact between
its two points (the two centers, or a center and its projection on a wall), with a line
width proportional to the normal force. --index picks the snapshot (0-based; negative
counts from the end; default -1, the last). Works headless (Agg backend).
"""
import argparse
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import h5py  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402


def read(path, index):
    with h5py.File(path, "r") as f:
        if "snapshots" not in f or len(f["snapshots"]) == 0:
            raise SystemExit(f"plot_snapshot: {path} has no snapshots")
        names = sorted(f["snapshots"].keys())
        if not -len(names) <= index < len(names):
            raise SystemExit(f"plot_snapshot: index {index} out of range ({len(names)} snapshots in {path})")
        g = f["snapshots"][names[index]]
        s = {"name": names[index], "index": index % len(names), "count": len(names)}
        s["time"] = float(g.attrs.get("time", 0.0))
        s["step"] = int(g.attrs.get("step", 0))
        s["box"] = np.asarray(g.attrs["box"], float) if "box" in g.attrs else None
        s["periodic_x"] = bool(g.attrs.get("periodic_x", 0))
        p = g["particles"]
        s["x"] = np.asarray(p["x"], float).reshape(-1, 3)[:, :2]
        s["r"] = np.asarray(p["radius"], float).reshape(-1)
        c = g["contacts"] if "contacts" in g else None
        if c is not None and c["points"].shape[0] > 0:
            s["pts"] = np.asarray(c["points"], float).reshape(-1, 2, 3)[:, :, :2]
            s["fn"] = np.asarray(c["fn"], float).reshape(-1)
        else:
            s["pts"] = np.zeros((0, 2, 2))
            s["fn"] = np.zeros(0)
        walls = []
        if "walls" in g and "pos" in g["walls"]:
            w = g["walls"]
            n = w["pos"].shape[0]
            for k in range(n):
                walls.append({
                    "axis": int(w["axis"][k]),
                    "pos": float(w["pos"][k]),
                    "lo": float(w["lo"][k]) if "lo" in w else -math.inf,
                    "hi": float(w["hi"][k]) if "hi" in w else math.inf,
                })
        s["walls"] = walls
        scene = g.attrs.get("scene", b"")
        scene = scene.decode(errors="replace") if isinstance(scene, (bytes, np.bytes_)) else str(scene)
        s["scene"] = scene.rstrip("\0")
    return s


def extent(s):
    """Bounding box of what is drawn: the particles, the walls and the box."""
    x, r = s["x"], s["r"]
    if len(r):
        lo = [np.min(x[:, 0] - r), np.min(x[:, 1] - r)]
        hi = [np.max(x[:, 0] + r), np.max(x[:, 1] + r)]
    else:
        lo, hi = [0.0, 0.0], [1.0, 1.0]
    for w in s["walls"]:
        a = w["axis"]
        lo[a] = min(lo[a], w["pos"])
        hi[a] = max(hi[a], w["pos"])
    if s["box"] is not None and s["periodic_x"]:
        lo[0] = min(lo[0], s["box"][0])
        hi[0] = max(hi[0], s["box"][1])
    return lo, hi


def plot(s, out):
    lo, hi = extent(s)
    w, h = max(hi[0] - lo[0], 1e-12), max(hi[1] - lo[1], 1e-12)
    width_in = 8.0
    height_in = min(max(width_in * h / w, 2.0), 24.0) + 0.6
    fig, ax = plt.subplots(figsize=(width_in, height_in))

    x, r = s["x"], s["r"]
    disks = [Circle((x[k, 0], x[k, 1]), r[k]) for k in range(len(r))]
    thin = len(r) > 20000
    ax.add_collection(PatchCollection(disks, facecolor="#dcdcdc", edgecolor="none" if thin else "#7f7f7f",
                                      linewidth=0.3, zorder=1))

    # force chains: width proportional to the normal force
    fn = s["fn"]
    if len(fn) and np.max(fn) > 0:
        keep = fn > 0
        seg, f = s["pts"][keep], fn[keep]
        if s["box"] is not None and s["periodic_x"] and len(seg):
            # a contact across the periodic boundary reaches outside the box: draw its
            # other half too, shifted back by one period
            L, x0, x1 = s["box"][1] - s["box"][0], s["box"][0], s["box"][1]
            right, left = np.max(seg[:, :, 0], axis=1) > x1, np.min(seg[:, :, 0], axis=1) < x0
            shift = np.zeros_like(seg)
            shift[:, :, 0] = -L
            seg = np.concatenate([seg, seg[right] + shift[right], seg[left] - shift[left]])
            f = np.concatenate([f, f[right], f[left]])
        d_pt = 2.0 * (np.mean(r) if len(r) else 0.5) / w * width_in * 72.0  # a diameter in points
        lw_max = float(np.clip(0.35 * d_pt, 0.3, 6.0))
        ax.add_collection(LineCollection(seg, linewidths=lw_max * f / np.max(f), colors="#b2182b",
                                         capstyle="round", zorder=2))

    # walls as thick lines over their extent (clipped to what is drawn)
    pad = 0.02 * max(w, h)
    for wl in s["walls"]:
        a, pos = wl["axis"], wl["pos"]
        t = 1 - a  # the direction along the wall
        a0 = max(wl["lo"], lo[t] - pad) if math.isfinite(wl["lo"]) else lo[t] - pad
        a1 = min(wl["hi"], hi[t] + pad) if math.isfinite(wl["hi"]) else hi[t] + pad
        if a == 1:
            ax.plot([a0, a1], [pos, pos], color="#1f4e79", linewidth=3, solid_capstyle="butt", zorder=3)
        else:
            ax.plot([pos, pos], [a0, a1], color="#1f4e79", linewidth=3, solid_capstyle="butt", zorder=3)

    if s["box"] is not None and s["periodic_x"]:
        for xb in s["box"][:2]:
            ax.axvline(xb, color="#888888", linestyle=":", linewidth=0.8, zorder=0)

    if s["box"] is not None and s["periodic_x"]:
        lo[0], hi[0] = min(lo[0], s["box"][0]), max(hi[0], s["box"][1])
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    name = (s["scene"] + ": ") if s["scene"] else ""
    ax.set_title(f"{name}step {s['step']}, t = {s['time']:.6g}  ({len(r)} disks, {len(fn)} contacts)")
    fig.tight_layout()
    fig.savefig(out, dpi=150)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", help="snapshot file (.h5) written by nscd")
    ap.add_argument("-o", "--output", help="PNG to write (default: FILE with .png)")
    ap.add_argument("--index", type=int, default=-1, help="snapshot index (default -1: the last)")
    a = ap.parse_args(argv)
    out = a.output or os.path.splitext(a.file)[0] + ".png"
    s = read(a.file, a.index)
    plot(s, out)
    print(f"plot_snapshot: {out} (snapshot {s['index']} of {s['count']}, step {s['step']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
