#!/usr/bin/env python3
"""Solid fraction, coordination and fabric of packings written by nscd (HDF5 snapshots).

For each file (the last snapshot): solid fraction phi = disk area / (Lx (y_top - y_bottom)),
the walls' normal contact force over P Lx, the largest overlap, and over the force-carrying
particle-particle contacts (fn > 1e-6 <fn>): the coordination number Z = 2 contacts / disks
(rattlers included) and the fabric tensor F = <n n>: anisotropy a = 2 (l1 - l2) / (l1 + l2)
and the angle of its major axis from x (degrees). Prints one CSV row per file.

    /usr/bin/python3 runs/packing/equilibrium.py FILE.h5 ... [--pressure 0.25] [--label NAME]
"""
import argparse
import h5py
import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("files", nargs="+")
ap.add_argument("--pressure", type=float, default=0.25)
ap.add_argument("--label", default="")
a = ap.parse_args()
print("label,file,disks,Lx,Ly,phi,Z,fabric_anisotropy,fabric_angle_deg,max_overlap,bottom_force_over_PLx,top_force_over_PLx")
for path in a.files:
    f = h5py.File(path, "r")
    g = f["snapshots"][sorted(f["snapshots"].keys())[-1]]
    box = g.attrs["box"]
    Lx = box[1] - box[0]
    r = g["particles"]["radius"][()]
    wp = g["walls"]["pos"][()]
    Ly = wp[1] - wp[0]
    phi = np.pi * np.sum(r ** 2) / (Lx * Ly)
    c = g["contacts"]
    w = c["wall"][()]
    fn = c["fn"][()]
    nrm = c["normal"][()]
    gap = c["gap"][()]
    pp = w < 0
    act = pp & (fn > 1e-6 * fn[pp].mean())
    n = nrm[act][:, :2]
    F = (n[:, :, None] * n[:, None, :]).mean(axis=0)
    l, v = np.linalg.eigh(F)
    an = 2 * (l[1] - l[0]) / (l[1] + l[0])
    ang = np.degrees(np.arctan2(v[1, 1], v[0, 1])) % 180
    Z = 2 * act.sum() / len(r)
    fb = fn[w == 0].sum() / (a.pressure * Lx)
    ft = fn[w == 1].sum() / (a.pressure * Lx)
    print("%s,%s,%d,%.4f,%.4f,%.5f,%.4f,%.5f,%.1f,%.3e,%.5f,%.5f" % (a.label, path.split("/")[-1], len(r), Lx, Ly, phi, Z, an, ang,
                                                                max(0.0, -gap.min()), fb, ft))
