#!/usr/bin/python3
"""Stability stress tests of nscd-sim (issue 4, item 5; docs/stability.md).

    /usr/bin/python3 runs/stability/run.py [--bin build/nscd-sim] [--only GROUP,...]

Every case is one nscd-sim run on 1 rank with a JSON summary (-cd_summary) and, for runs of
several steps, a per-step CSV; a row of stability.csv records what the solver did: status of
the last solve (converged / max_sweeps / diverged), the worst status over the steps, sweeps,
natural-map error, largest penetration over the steps, largest Coulomb violation, Z, time.
A run that crashes, hangs (timeout) or exits non-zero is recorded as such with its last
line of stderr. Groups:

  mixed     Fig. 9.2a: sweeps to ||F||/||q|| <= 1e-4 for forces from scratch on a relaxed
            dense packing vs the parallel fraction p of solver "mixed" (fixed random
            parallel set per solve), with variants: n 500 / 1000, seeds, frictionless,
            relaxation omega 0.7 / 0.5, the thesis's criterion II, and the schedules of the
            parallel set: drawn once or every sweep (-cd_mixed_redraw), solved at the sweep's
            start, inline in the random order or after the sequential contacts (-cd_mixed_phase)
  pcz       Fig. 9.2b: p_c against the coordination number Z on snapshots of the gas scene
            compressing (1000 disks)
  friction  mu = 0 ... 10 on the packing: forces from scratch and 10 dynamic steps
  mass      wall/disk mass ratios 1e-3 ... 1e3 (-cd_wall_mass) on the packing and the chain
  massratio disk/disk mass ratios 10 ... 1e3 (-cd_mass_ratio: half of the disks heavier) on
            the packing (from scratch and 10 warm-started steps) and on chains of 24 and 100
  chain     chains of 100, 300, 1000 disks to 1e-4 and 1e-6, exact answer R_n = F dt checked
  dt        dt = 1e-5 ... 1 on the packing and on the compressing gas
  jammed    packing under P = 25 (100 x the default), prepared frictionless, from scratch

Work files (HDF5 snapshots, JSON, CSV) go to runs/stability/work/ (not committed). The
results: stability.csv and table.md (the markdown tables) next to this script. About 6 min
of CPU on one core.
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, '..', '..'))
WORK = os.path.join(HERE, 'work')
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT='1', OMPI_ALLOW_RUN_AS_ROOT_CONFIRM='1')

P_LIST = [0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 1.0]
P_GRID_Z = [0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0]
# Schedules of the mixed update's parallel set: (name, options).
SCHEDULES = [('fixed/start', []),
             ('redrawn/start', ['-cd_mixed_redraw', 'true', '-cd_mixed_phase', 'start']),
             ('redrawn/inline', ['-cd_mixed_redraw', 'true', '-cd_mixed_phase', 'inline']),
             ('redrawn/end', ['-cd_mixed_redraw', 'true', '-cd_mixed_phase', 'end'])]
SOLVE = ['-cd_convergence', 'natural', '-cd_tol', '1e-4']
FIELDS = ['group', 'case', 'scene', 'n', 'solver', 'schedule', 'p', 'omega', 'mu', 'convergence', 'dt',
          'wall_mass', 'mass_ratio', 'steps', 'status', 'worst', 'sweeps', 'sweeps_max', 'error',
          'max_penetration', 'max_coulomb', 'Z', 'force_error', 'time_s', 'rc', 'message']
STATUS = {0: 'converged', 1: 'max_sweeps', 2: 'diverged'}
RANK = {'converged': 0, 'max_sweeps': 1, 'diverged': 2}

rows = []
BIN = None


def opt(args, name, default=''):
    return args[args.index(name) + 1] if name in args else default


def run(group, case, args, timeout=600, meta=None, extra=None):
    """One nscd-sim run; returns its row (also appended to rows)."""
    tag = '%s_%d' % (group, len(rows))
    js = os.path.join(WORK, 'json', tag + '.json')
    cs = os.path.join(WORK, 'csv', tag + '.csv')
    for f in (js, cs):
        if os.path.exists(f):
            os.remove(f)
    cmd = [BIN] + args + ['-cd_summary', js, '-cd_csv', cs, '-cd_quiet']
    row = dict(group=group, case=case, scene=opt(args, '-cd_scene', 'packing'), n=opt(args, '-cd_n', '511'),
               solver=opt(args, '-cd_solver_type', 'nlgs'), p=opt(args, '-cd_parallel_fraction', ''),
               schedule=('%s/%s' % ('redrawn' if opt(args, '-cd_mixed_redraw', 'false') == 'true' else 'fixed',
                                    opt(args, '-cd_mixed_phase', 'start'))
                         if opt(args, '-cd_solver_type') == 'mixed' else ''),
               omega=opt(args, '-cd_omega', '1'), mu=opt(args, '-cd_mu', '0.5'),
               convergence=opt(args, '-cd_convergence', 'global'), dt=opt(args, '-cd_dt', '0.02'),
               wall_mass=opt(args, '-cd_wall_mass', ''), mass_ratio=opt(args, '-cd_mass_ratio', ''),
               steps=opt(args, '-cd_steps', '100'))
    row.update(meta or {})
    t0 = time.time()
    try:
        pr = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=timeout)
        row['rc'] = pr.returncode
        err = [l for l in pr.stderr.splitlines() if l.strip()]
        said = [l for l in (pr.stdout + '\n' + pr.stderr).splitlines() if 'error:' in l]
        row['message'] = (said or err or [''])[-1][:160] if pr.returncode != 0 else ''
        warn = [l for l in (pr.stdout + pr.stderr).splitlines() if 'WARNING' in l]
        if warn and not row['message']:
            row['message'] = warn[-1].strip()[:160]
    except subprocess.TimeoutExpired:
        row['rc'] = 'timeout'
        row['message'] = 'no answer after %d s' % timeout
    row['time_s'] = '%.2f' % (time.time() - t0)
    if os.path.exists(js):
        d = json.load(open(js))
        row['status'] = d.get('status_last', '')
        row['sweeps'] = d.get('sweeps_last', '')
        row['error'] = '%.3g' % d['error_last'] if 'error_last' in d else ''
        row['max_penetration'] = '%.3g' % d.get('max_penetration', float('nan'))
        row['max_coulomb'] = '%.3g' % d.get('max_coulomb_violation', float('nan'))
        m = d.get('measurements', {})
        if 'coordination' in m:
            row['Z'] = '%.3f' % m['coordination']
    elif row['rc'] == 'timeout':
        row['status'] = 'timeout'
    elif row['rc'] != 0:
        row['status'] = 'rejected' if 'error:' in row.get('message', '') else 'crash'
    if os.path.exists(cs):
        st = list(csv.DictReader(open(cs)))
        if st:
            row['worst'] = STATUS[max(int(r['status']) for r in st)]
            row['sweeps_max'] = max(int(r['sweeps']) for r in st)
            row['max_penetration'] = '%.3g' % max(float(r['max_penetration']) for r in st)
    if extra:
        extra(row)
    rows.append(row)
    print('%-9s %-34s %-11s sweeps %-7s err %-9s pen %-9s %6ss %s' % (
        group, case[:34], row.get('status', ''), row.get('sweeps', ''), row.get('error', ''),
        row.get('max_penetration', ''), row['time_s'], row.get('message', '')[:60]), flush=True)
    return row


def h5_copy_last(src, dst, index=-1, wall_mass_factor=None, wall_mu=None):
    """dst = one snapshot of src (the last by default), optionally with the top wall's mass
    scaled and every wall's mu replaced: a restart takes its walls from the file, so
    -cd_wall_mass and -cd_mu_wall do not act on -cd_load."""
    with h5py.File(src, 'r') as f, h5py.File(dst, 'w') as g:
        for k, v in f.attrs.items():
            g.attrs[k] = v
        keys = sorted(f['snapshots'])
        s = g.create_group('snapshots')
        f.copy(f['snapshots/' + keys[index]], s, name='000000')
        w = s['000000/walls']
        if wall_mass_factor is not None:
            m = w['mass'][()]
            m[1] *= wall_mass_factor
            w['mass'][...] = m
        if wall_mu is not None:
            w['mu'][...] = np.full(w['mu'].shape, wall_mu)
    return dst


def relaxed_packing(n, mu, name):
    """Packing of n disks relaxed by 20 tight steps (removes the compression's overlaps)."""
    base = os.path.join(WORK, name)
    if not os.path.exists(base + '.h5'):
        run('prep', 'relax packing n %d mu %s' % (n, mu),
            ['-cd_scene', 'packing', '-cd_n', str(n), '-cd_mu', mu, '-cd_mu_wall', mu, '-cd_steps', '20',
             '-cd_convergence', 'natural', '-cd_tol', '1e-6', '-cd_max_sweeps', '20000', '-cd_check_interval', '20',
             '-cd_output', base])
    return base + '.h5'


def from_scratch(h5, n, scene='packing'):
    return ['-cd_scene', scene, '-cd_n', str(n), '-cd_prep_steps', '1', '-cd_load', h5, '-cd_steps', '1',
            '-cd_from_scratch']


# ---------------------------------------------------------------------------------------

def group_mixed():
    b500 = relaxed_packing(500, '0.5', 'base500')
    b1000 = relaxed_packing(1000, '0.5', 'base1000')
    b500f = relaxed_packing(500, '1e-9', 'base500_mu1e-9')
    variants = [
        ('n500 mu0.5', b500, 500, [], 20000),
        ('n500 mu0.5 seed2', b500, 500, ['-cd_solver_seed', '2'], 20000),
        ('n500 mu0.5 seed3', b500, 500, ['-cd_solver_seed', '3'], 20000),
        ('n1000 mu0.5', b1000, 1000, [], 50000),
        ('n500 mu1e-9 (frictionless)', b500f, 500, ['-cd_mu', '1e-9', '-cd_mu_wall', '1e-9'], 20000),
        ('n500 mu0 exact', b500f, 500, ['-cd_mu', '0', '-cd_mu_wall', '0'], 20000),
        ('n500 mu0.5 omega0.7', b500, 500, ['-cd_omega', '0.7'], 20000),
        ('n500 mu0.5 omega0.5', b500, 500, ['-cd_omega', '0.5'], 20000),
    ]
    # mu0 exact: the file's walls carry mu 1e-9; make them frictionless too.
    b500f0 = h5_copy_last(b500f, os.path.join(WORK, 'base500_mu0.h5'), wall_mu=0.0)
    for name, h5, n, extra, ms in variants:
        if 'mu0 exact' in name:
            h5 = b500f0
        for p in P_LIST:
            run('mixed', '%s p%g' % (name, p),
                from_scratch(h5, n) + ['-cd_solver_type', 'mixed', '-cd_parallel_fraction', str(p),
                                       '-cd_max_sweeps', str(ms)] + SOLVE + extra, meta=dict(variant=name))
    for p in P_LIST:
        run('mixed', 'n500 mu0.5 criterion II p%g' % p,
            from_scratch(b500, 500) + ['-cd_solver_type', 'mixed', '-cd_parallel_fraction', str(p),
                                       '-cd_max_sweeps', '20000', '-cd_convergence', 'global', '-cd_alpha', '1e-6'],
            meta=dict(variant='n500 mu0.5 criterion II'))
    # The schedules of the parallel set (thesis 9.3.2 does not say which it used).
    for sched, sopt in SCHEDULES[1:]:
        for name, h5, n, extra, ms in [('n500 mu0.5', b500, 500, [], 20000),
                                       ('n500 mu0.5 seed2', b500, 500, ['-cd_solver_seed', '2'], 20000),
                                       ('n500 mu0.5 seed3', b500, 500, ['-cd_solver_seed', '3'], 20000),
                                       ('n1000 mu0.5', b1000, 1000, [], 50000)]:
            if sched == 'redrawn/start' and 'seed' in name:
                continue
            v = '%s %s' % (name, sched)
            for p in P_LIST:
                run('mixed', '%s p%g' % (v, p),
                    from_scratch(h5, n) + ['-cd_solver_type', 'mixed', '-cd_parallel_fraction', str(p),
                                           '-cd_max_sweeps', str(ms)] + SOLVE + sopt + extra, meta=dict(variant=v))


def compressing_gas(n=1000):
    """The gas scene compressed by its top wall (Fig. 9.1), a snapshot every 100 steps."""
    gas = os.path.join(WORK, 'gas%d' % n)
    if not os.path.exists(gas + '.h5'):
        run('prep', 'gas n %d compressing' % n, ['-cd_scene', 'gas', '-cd_n', str(n), '-cd_steps', '7000',
                                                 '-cd_output', gas, '-cd_output_every', '100', '-cd_max_sweeps', '2000',
                                                 '-cd_measure_every', '100'] + SOLVE)
    return gas


def group_pcz():
    n = 1000
    gas = compressing_gas(n)
    with h5py.File(gas + '.h5', 'r') as f:
        keys = sorted(f['snapshots'])
        ncont = [int(f['snapshots/' + k].attrs['n_contacts']) for k in keys]
        steps = [int(f['snapshots/' + k].attrs['step']) for k in keys]
    # Snapshots from the first contacts to the end: ten, denser near jamming.
    first = next(i for i, c in enumerate(ncont) if c > 0.1 * n)
    idx = sorted(set([first + int(round(x * (len(keys) - 1 - first))) for x in
                      [0, 0.15, 0.3, 0.4, 0.45, 0.5, 0.55, 0.6, 0.8, 1.0]]))
    for i in idx:
        h5 = h5_copy_last(gas + '.h5', os.path.join(WORK, 'gas1000_s%04d.h5' % i), index=i)
        for sched, sopt in SCHEDULES:
            bad = 0
            for p in P_GRID_Z:
                meta = dict(variant='gas step %d %s' % (steps[i], sched), snapshot_step=steps[i])
                r = run('pcz', 'gas step %d %s p%g' % (steps[i], sched, p),
                        from_scratch(h5, n, 'gas') + ['-cd_solver_type', 'mixed', '-cd_parallel_fraction', str(p),
                                                      '-cd_max_sweeps', '20000'] + SOLVE + sopt, meta=meta)
                bad = bad + 1 if r.get('status') != 'converged' else 0
                if bad >= 2:  # past p_c: the rest of the grid diverges too
                    break


def group_friction():
    b500 = relaxed_packing(500, '0.5', 'base500')
    for mu in ['0', '1e-9', '0.5', '1', '2', '5', '10']:
        h5 = h5_copy_last(b500, os.path.join(WORK, 'base500_wallmu%s.h5' % mu), wall_mu=float(mu))
        common = ['-cd_mu', mu, '-cd_mu_wall', mu, '-cd_max_sweeps', '20000'] + SOLVE
        run('friction', 'packing mu %s from scratch' % mu, from_scratch(h5, 500) + common)
        run('friction', 'packing mu %s 10 steps' % mu,
            ['-cd_scene', 'packing', '-cd_n', '500', '-cd_prep_steps', '1', '-cd_load', h5, '-cd_steps', '10'] + common)


def chain_force_error(h5, F=1.0, dt=0.02):
    def f(row):
        try:
            with h5py.File(h5, 'r') as g:
                rn = g['snapshots/' + sorted(g['snapshots'])[-1] + '/contacts/rn'][()]
            row['force_error'] = '%.2e' % np.max(np.abs(rn / (F * dt) - 1))
        except (OSError, KeyError):
            pass
    return f


def group_mass():
    b500 = relaxed_packing(500, '0.5', 'base500')
    with h5py.File(b500, 'r') as f:
        m_layer = float(f['snapshots/' + sorted(f['snapshots'])[-1] + '/walls/mass'][1])
    for fac in [1e-3, 1e-2, 1e-1, 1, 10, 100, 1e3]:
        h5 = h5_copy_last(b500, os.path.join(WORK, 'base500_wm%g.h5' % fac), wall_mass_factor=fac)
        run('mass', 'packing wall %g x layer, from scratch' % fac,
            from_scratch(h5, 500) + ['-cd_max_sweeps', '20000'] + SOLVE,
            meta=dict(wall_mass='%.4g' % (fac * m_layer)))
    for fac in [1e-3, 1e-1, 1, 10, 1e3]:
        run('mass', 'packing built with wall %g x layer, 10 steps' % fac,
            ['-cd_scene', 'packing', '-cd_n', '500', '-cd_wall_mass', '%.6g' % (fac * m_layer), '-cd_steps', '10',
             '-cd_max_sweeps', '20000'] + SOLVE)
    m_disk = math.pi / 4  # chain disks: d = 1, rho = 1
    for fac in [1e-3, 1e-2, 1e-1, 1, 10, 100, 1e3]:
        out = os.path.join(WORK, 'chain_wm%g' % fac)
        run('mass', 'chain 100, plate %g x disk' % fac,
            ['-cd_scene', 'chain', '-cd_n', '100', '-cd_wall_mass', '%.6g' % (fac * m_disk), '-cd_steps', '1',
             '-cd_max_sweeps', '1000000', '-cd_check_interval', '20', '-cd_output', out] + SOLVE,
            extra=chain_force_error(out + '.h5'))


def group_massratio():
    """Disk/disk mass ratios: half of the disks (hash of seed and id) -cd_mass_ratio heavier.
    The static answers do not depend on the masses; W's conditioning does."""
    b500 = relaxed_packing(500, '0.5', 'base500')
    for R in [1, 10, 100, 1000]:
        run('massratio', 'packing 500, ratio %g, from scratch' % R,
            from_scratch(b500, 500) + ['-cd_mass_ratio', '%g' % R, '-cd_max_sweeps', '400000'] + SOLVE)
    for R in [1, 10, 100, 1000]:
        run('massratio', 'packing 500, ratio %g, 10 steps' % R,
            ['-cd_scene', 'packing', '-cd_n', '500', '-cd_prep_steps', '1', '-cd_load', b500, '-cd_steps', '10',
             '-cd_mass_ratio', '%g' % R, '-cd_max_sweeps', '400000'] + SOLVE)
    for n in [24, 100]:
        for R in [1, 10, 100, 1000]:
            out = os.path.join(WORK, 'chain%d_mr%g' % (n, R))
            run('massratio', 'chain %d, ratio %g, to 1e-6' % (n, R),
                ['-cd_scene', 'chain', '-cd_n', str(n), '-cd_steps', '1', '-cd_mass_ratio', '%g' % R,
                 '-cd_max_sweeps', '6000000', '-cd_check_interval', '100', '-cd_output', out,
                 '-cd_convergence', 'natural', '-cd_tol', '1e-6'], extra=chain_force_error(out + '.h5'))


def group_chain():
    for tol in ['1e-4', '1e-6']:
        for n in [100, 300, 1000]:
            out = os.path.join(WORK, 'chain%d_%s' % (n, tol))
            run('chain', 'chain %d to %s' % (n, tol),
                ['-cd_scene', 'chain', '-cd_n', str(n), '-cd_steps', '1', '-cd_max_sweeps', '3000000',
                 '-cd_check_interval', '100' if tol == '1e-4' else '1000', '-cd_output', out,
                 '-cd_convergence', 'natural', '-cd_tol', tol], extra=chain_force_error(out + '.h5'))


def group_dt():
    b500 = relaxed_packing(500, '0.5', 'base500')
    gas = compressing_gas(1000) + '.h5'
    # The gas just before the wall reaches the dense bottom layer (largest kinetic energy).
    with h5py.File(gas, 'r') as f:
        keys = sorted(f['snapshots'])
        ke = [float(np.sum(f['snapshots/%s/particles/mass' % k][()] *
                           np.sum(f['snapshots/%s/particles/v' % k][()] ** 2, axis=1))) for k in keys]
        i = int(np.argmax(ke))
        gstep = int(f['snapshots/' + keys[i]].attrs['step'])
    gh5 = h5_copy_last(gas, os.path.join(WORK, 'gas1000_dt.h5'), index=i)
    for dt in ['1e-5', '1e-4', '1e-3', '1e-2', '0.02', '0.05', '0.1', '0.2', '0.5', '1']:
        run('dt', 'packing dt %s, 10 steps' % dt,
            ['-cd_scene', 'packing', '-cd_n', '500', '-cd_prep_steps', '1', '-cd_load', b500, '-cd_dt', dt,
             '-cd_steps', '10', '-cd_max_sweeps', '20000'] + SOLVE, timeout=300)
        run('dt', 'gas (step %d) dt %s, 20 steps' % (gstep, dt),
            ['-cd_scene', 'gas', '-cd_n', '1000', '-cd_load', gh5, '-cd_dt', dt, '-cd_steps', '20',
             '-cd_max_sweeps', '20000'] + SOLVE, timeout=300)
    for dt in ['0', '-0.1']:
        run('dt', 'packing dt %s (invalid)' % dt,
            ['-cd_scene', 'packing', '-cd_n', '500', '-cd_prep_steps', '1', '-cd_load', b500, '-cd_dt', dt,
             '-cd_steps', '1'] + SOLVE, timeout=60)


def group_jammed():
    out = os.path.join(WORK, 'jammed500')
    run('jammed', 'packing P 25, prep mu 0, from scratch',
        ['-cd_scene', 'packing', '-cd_n', '500', '-cd_pressure', '25', '-cd_prep_mu', '0', '-cd_steps', '1',
         '-cd_from_scratch', '-cd_max_sweeps', '50000', '-cd_output', out] + SOLVE)
    run('jammed', 'packing P 25, 10 more steps',
        ['-cd_scene', 'packing', '-cd_n', '500', '-cd_pressure', '25', '-cd_prep_steps', '1', '-cd_load',
         out + '.h5', '-cd_steps', '10', '-cd_max_sweeps', '50000'] + SOLVE)


GROUPS = dict(mixed=group_mixed, pcz=group_pcz, friction=group_friction, mass=group_mass, massratio=group_massratio,
              chain=group_chain,
              dt=group_dt, jammed=group_jammed)

# ---------------------------------------------------------------------------------------


def cell(r):
    """Pivot cell of a p sweep: sweeps to tolerance, or how the run ended."""
    s = r.get('status', '')
    if s == 'converged':
        c = str(r['sweeps'])
        if r.get('convergence') == 'global':
            c += ' (%s)' % r['error']
        return c
    if s == 'diverged':
        return '**div %s**' % r['sweeps']
    if s == 'max_sweeps':
        return 'cap (%s)' % r['error']
    return s


def write_tables(path):
    L = []
    mixed = [r for r in rows if r['group'] == 'mixed']
    if mixed:
        L += ['### Mixed update: sweeps to ||F||/||q|| <= 1e-4 vs parallel fraction p (forces from scratch)', '',
              'Cell: sweeps to tolerance; **div N**: reported diverged after N sweeps; cap (e): sweep cap reached '
              'with error e; criterion II: sweeps (natural-map error when it stopped).', '']
        ps = P_LIST
        L.append('| variant | ' + ' | '.join('p=%g' % p for p in ps) + ' |')
        L.append('| --- |' + ' --- |' * len(ps))
        seen = []
        for r in mixed:
            if r['variant'] not in seen:
                seen.append(r['variant'])
        for v in seen:
            cells = {float(r['p']): cell(r) for r in mixed if r['variant'] == v}
            L.append('| %s | ' % v + ' | '.join(cells.get(p, '') for p in ps) + ' |')
        L.append('')
    pcz = [r for r in rows if r['group'] == 'pcz' and r.get('status') not in ('skipped',)]
    if pcz:
        L += ['### p_c vs coordination number Z (gas of 1000 disks compressing, forces from scratch)', '',
              'p_c: largest p of the grid %s up to which every run converged (the first failure and the next are run).'
              % ', '.join('%g' % p for p in P_GRID_Z), '',
              'Schedules: fixed/start = one parallel set per solve, solved from the sweep\'s start values; '
              'redrawn/X = a new set every sweep, solved at the start, inline in the order or at the end. '
              'Cell: p_c (first failure).', '',
              '| snapshot step | Z | ' + ' | '.join(s for s, _ in SCHEDULES) + ' |',
              '| --- | --- |' + ' --- |' * len(SCHEDULES)]
        for s, z, res in pc_table():
            L.append('| %d | %s | ' % (s, z) + ' | '.join('%s (%s)' % r for r in res) + ' |')
        L.append('')
    for g, title in [('friction', 'Friction'), ('mass', 'Mass ratios (top wall / plate)'),
                     ('massratio', 'Mass ratios between disks (half of them heavier)'), ('chain', 'Long chains'),
                     ('dt', 'Time step'), ('jammed', 'Jammed packing'), ('prep', 'Preparation runs')]:
        rs = [r for r in rows if r['group'] == g]
        if not rs:
            continue
        L += ['### ' + title, '', '| case | status (worst) | sweeps (max) | error | max pen. | max Coulomb | '
              'Z | R_n/(F dt)-1 | time s | rc / message |', '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
        for r in rs:
            st = r.get('status', '')
            if r.get('worst') and r['worst'] != st:
                st += ' (%s)' % r['worst']
            sw = str(r.get('sweeps', ''))
            if r.get('sweeps_max') not in (None, '') and str(r['sweeps_max']) != sw:
                sw += ' (%s)' % r['sweeps_max']
            msg = str(r.get('rc', ''))
            if r.get('message'):
                msg += ' ' + r['message'].replace('|', '/')
            L.append('| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |' % (
                r['case'], st, sw, r.get('error', ''), r.get('max_penetration', ''), r.get('max_coulomb', ''),
                r.get('Z', ''), r.get('force_error', ''), r.get('time_s', ''), msg))
        L.append('')
    open(path, 'w').write('\n'.join(L))


def pc_table():
    out = []
    pcz = [r for r in rows if r['group'] == 'pcz']
    steps = sorted(set(int(r['snapshot_step']) for r in pcz))
    for s in steps:
        rs = [r for r in pcz if int(r['snapshot_step']) == s]
        z = next((r.get('Z', '') for r in rs if float(r['p']) == 0 and r.get('Z')), '')
        res = []
        for sched, _ in SCHEDULES:
            ok, first = None, ''
            for r in sorted([r for r in rs if r.get('schedule') == sched], key=lambda r: float(r['p'])):
                if r.get('status') == 'converged' and not first:
                    ok = r['p']
                elif not first:
                    first = '%s at p=%s' % (r.get('status'), r['p'])
            res.append((ok if ok is not None else '-', first or 'none up to 1'))
        out.append((s, z, res))
    return out


def main():
    global BIN, rows
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--bin', default=os.path.join(ROOT, 'build', 'nscd-sim'))
    ap.add_argument('--only', default='', help='comma-separated groups (default: all); rows of other groups are kept')
    ap.add_argument('--fresh', action='store_true', help='remove work/ first (recompute the relaxed packings)')
    a = ap.parse_args()
    BIN = os.path.abspath(a.bin)
    if a.fresh and os.path.isdir(WORK):
        shutil.rmtree(WORK)
    for d in ('json', 'csv'):
        os.makedirs(os.path.join(WORK, d), exist_ok=True)
    out_csv = os.path.join(HERE, 'stability.csv')
    groups = [g for g in a.only.split(',') if g] or list(GROUPS)
    kept = []
    if a.only and os.path.exists(out_csv):
        kept = [r for r in csv.DictReader(open(out_csv)) if r['group'] not in groups]
    t0 = time.time()
    for g in groups:
        GROUPS[g]()
    rows = kept + rows
    keys = FIELDS + ['variant', 'snapshot_step']
    with open(out_csv, 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction='ignore')
        w.writeheader()
        for r in rows:
            w.writerow(r)
    write_tables(os.path.join(HERE, 'table.md'))
    print('%d runs in %.0f s: %s, %s' % (len(rows), time.time() - t0, out_csv, os.path.join(HERE, 'table.md')))


if __name__ == '__main__':
    main()
