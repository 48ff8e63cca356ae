#!/usr/bin/python3
"""mixed_p.png from stability.csv (runs/stability/run.py; docs/stability.md):
(a) sweeps to ||F||/||q|| <= 1e-4 vs the parallel fraction p of the mixed update, diverged
    runs marked x at the sweep where the solver reported the divergence, capped runs ^;
(b) p_c (largest p of the grid up to which every run converged) vs the coordination number Z
    of snapshots of the compressing gas (thesis Fig. 9.2b).

    /usr/bin/python3 runs/stability/plot.py [stability.csv] [-o mixed_p.png]
"""
import argparse
import csv
import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


SCHEDULES = ['fixed/start', 'redrawn/start', 'redrawn/inline', 'redrawn/end']


def pc_vs_z(rows):
    out = {k: [] for k in SCHEDULES}
    pcz = [r for r in rows if r['group'] == 'pcz']
    for s in sorted(set(int(r['snapshot_step']) for r in pcz)):
        rs = [r for r in pcz if int(r['snapshot_step']) == s]
        z = [float(r['Z']) for r in rs if float(r['p']) == 0 and r['Z']]
        if not z:
            continue
        for sched in out:
            pc = None
            for r in sorted([r for r in rs if r.get('schedule') == sched], key=lambda r: float(r['p'])):
                if r['status'] != 'converged':
                    break
                pc = float(r['p'])
            if pc is not None:
                out[sched].append((z[0], pc, s))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('csv', nargs='?', default=os.path.join(HERE, 'stability.csv'))
    ap.add_argument('-o', default=os.path.join(HERE, 'mixed_p.png'))
    a = ap.parse_args()
    rows = list(csv.DictReader(open(a.csv)))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 6.2), gridspec_kw=dict(width_ratios=[1.35, 1]))

    mixed = [r for r in rows if r['group'] == 'mixed' and r['status'] != 'skipped']
    variants = []
    for r in mixed:
        if r['variant'] not in variants:
            variants.append(r['variant'])
    # Seeds only repeat the first row; "mu0 exact" only shows the residual bug (docs/stability.md).
    shown = [v for v in variants if 'seed' not in v and 'exact' not in v and not v.startswith('n1000 mu0.5 redrawn')]
    cmap = plt.get_cmap('tab10')
    for k, v in enumerate(shown):
        rs = sorted([r for r in mixed if r['variant'] == v], key=lambda r: float(r['p']))
        c = cmap(k % 10)
        ls = '--' if 'redrawn' in v else '-'
        ok = [(float(r['p']), int(r['sweeps'])) for r in rs if r['status'] == 'converged']
        if ok:
            ax.plot(*zip(*ok), ls, marker='o', color=c, ms=4, label=v)
        else:
            ax.plot([], [], ls, marker='o', color=c, ms=4, label=v)
        div = [(float(r['p']), max(int(r['sweeps']), 1)) for r in rs if r['status'] == 'diverged']
        if div:
            ax.plot(*zip(*div), 'x', color=c, ms=8, mew=2)
        cap = [(float(r['p']), int(r['sweeps'])) for r in rs if r['status'] == 'max_sweeps']
        if cap:
            ax.plot(*zip(*cap), '^', color=c, ms=7, mfc='none', mew=1.5)
    ax.plot([], [], 'kx', ms=8, mew=2, label='x: reported diverged (at that sweep)')
    ax.plot([], [], 'k^', ms=7, mfc='none', label='^: sweep cap reached')
    ax.axvline(0.65, color='grey', ls=':', lw=1)
    ax.text(0.64, 35, 'thesis p_c ~ 0.65', color='grey', fontsize=8, rotation=90, va='bottom', ha='right')
    ax.set_xlim(-0.02, 1.02)
    ax.set_yscale('log')
    ax.set_xlabel('parallel fraction p')
    ax.set_ylabel('sweeps (to 1e-4, or until reported diverged / capped)')
    ax.set_title('(a) mixed update on a relaxed dense packing, forces from scratch', fontsize=10)
    ax.set_ylim(30, 6e4)
    ax.legend(fontsize=7.5, loc='upper center', bbox_to_anchor=(0.5, -0.13), ncol=3, frameon=False)
    ax.grid(alpha=0.3, which='both')

    pcs = pc_vs_z(rows)
    for sched, lab, m in [('fixed/start', 'set fixed per solve, solved at sweep start', 'o'),
                          ('redrawn/start', 'redrawn every sweep, solved at sweep start', 's'),
                          ('redrawn/inline', 'redrawn every sweep, solved inline', 'D'),
                          ('redrawn/end', 'redrawn every sweep, solved after the sequential ones', 'v')]:
        pts = sorted(pcs[sched])
        if pts:
            bx.plot([p[0] for p in pts], [p[1] for p in pts], '-' + m, label=lab)
    bx.axhline(0.65, color='grey', ls=':', lw=1, label='thesis: p_c ~ 0.65 (dense)')
    bx.set_xlabel('coordination number Z (active contacts per disk)')
    bx.set_ylabel('p_c (largest p converged)')
    bx.set_ylim(-0.03, 1.05)
    bx.set_title('(b) p_c vs Z, gas of 1000 disks compressing (Fig. 9.2b)', fontsize=10)
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.o, dpi=110)
    print(a.o)


if __name__ == '__main__':
    main()
