#!/usr/bin/env python3
"""Random `loopbound verify` runs: the guarantee checked against OpenSubdiv on meshes and options
nobody picked by hand.

Each run draws a mesh (data/, data/open/ and the meshes of ../shared/data with at most 3,000
faces), jitters, scales and offsets its control points (written as a new OBJ), and draws eps,
lookahead, layout, estimator, thread count and sometimes --parametric-bounds; a quarter of
the runs check the tiled refinement instead (--tiles; drawn from a generator of their own, so
the other draws of a seed are those of earlier sessions). A run passes when
verify exits 0 (every bound held, watertight, balanced), is refused when the input is bad
(exit 2: e.g. a valence outside the supported range), and fails otherwise; a failing run is
printed with everything needed to repeat it, and its input is kept.

    scripts/soundness_sweep.py [--binary build/default/tools/loopbound/loopbound]
                               [--seed 1] [--runs 100] [--shared ../shared/data]

Exit code 1 if any run failed. About 1-3 s per run on one core. Not part of CTest (the
regression cases there are fixed); the sessions' closing notes record the seeds run.
"""
import glob
import os
import random
import subprocess
import sys
import tempfile

import script_args

ROOT = script_args.ROOT


def meshes(shared):
    found = sorted(glob.glob(os.path.join(ROOT, 'data', '*.obj')) + glob.glob(os.path.join(ROOT, 'data', 'open', '*.obj')))
    found += sorted(glob.glob(os.path.join(shared, 'opensubdiv', '*.obj')))
    for path in sorted(glob.glob(os.path.join(shared, '*.obj'))):
        try:
            faces = sum(1 for line in open(path, errors='replace') if line.startswith('f '))
        except OSError:
            continue
        if faces <= 3000:
            found.append(path)
    return found


def transform(rng, src, dst):
    """Writes src with jittered, scaled and offset vertices to dst; returns what was drawn."""
    lines = open(src, errors='replace').read().split('\n')
    points = [list(map(float, l.split()[1:4])) for l in lines if l.startswith('v ')]
    lo = [min(p[i] for p in points) for i in range(3)]
    hi = [max(p[i] for p in points) for i in range(3)]
    diagonal = sum((hi[i] - lo[i]) ** 2 for i in range(3)) ** 0.5
    jitter = rng.choice([0, 0, 0.003, 0.01, 0.03]) * diagonal
    scale = 10 ** rng.uniform(-3, 4)
    offset = [rng.choice([0, 0, 1, 100, 1000]) * diagonal * rng.uniform(-1, 1) for _ in range(3)]
    out, k = [], 0
    for line in lines:
        if line.startswith('v '):
            p = points[k]
            k += 1
            q = [(p[i] + rng.uniform(-jitter, jitter) + offset[i]) * scale for i in range(3)]
            out.append('v %.17g %.17g %.17g' % tuple(q))
        else:
            out.append(line)
    open(dst, 'w').write('\n'.join(out))
    return {'jitter': jitter / diagonal if diagonal else 0.0, 'scale': scale, 'offset': offset}


def main():
    args = script_args.parse(__doc__, default_runs=100)
    rng = random.Random(args.seed)
    candidates = meshes(args.shared)
    work = tempfile.mkdtemp(prefix='loopbound_sweep_')
    passed = refused = failed = 0
    for run in range(args.runs):
        mesh = rng.choice(candidates)
        dst = os.path.join(work, 'input.obj')
        drawn = transform(rng, mesh, dst)
        eps = rng.choice(['0.07%', '0.1%', '0.2%', '0.5%', '1%'])
        options = ['--lookahead', rng.choice(['0', '1', '2', '2']), '--param', rng.choice(['exact', 'uniform']),
                   '--bound', rng.choice(['signed', 'signed', 'paper', 'frame']), '--threads', rng.choice(['1', '2'])]
        if rng.random() < 0.25:
            options.append('--parametric-bounds')
        if random.Random(args.seed * 1000003 + run).random() < 0.25:
            options.append('--tiles')  # (open and tagged inputs too: general faces)
        command = [args.binary, 'verify', dst, '--eps', eps, '--samples', '-1'] + options
        result = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        if result.returncode == 0:
            passed += 1
        elif result.returncode == 2:
            refused += 1
        else:
            failed += 1
            kept = os.path.join(work, 'failed_%d.obj' % run)
            os.replace(dst, kept)
            print('FAIL run %d: %s %s %s %s; input kept as %s; %s' % (
                run, mesh, eps, ' '.join(options), drawn, kept, result.stderr.strip().split('\n')[-3:]), flush=True)
    print('seed %d: %d runs, %d passed, %d refused (bad input), %d failed' % (args.seed, args.runs, passed, refused, failed))
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
