#!/usr/bin/env python3
"""Random `loopbound verify` runs: the guarantee checked against OpenSubdiv on meshes and options
nobody picked by hand.

Each run draws a mesh (data/, data/open/ and the meshes of ../shared/data with at most 3,000
faces), jitters, scales and offsets its control points (written as a new OBJ), and draws eps,
lookahead, layout, estimator, thread count and sometimes --parametric-bounds; a quarter of
the runs check the tiled refinement instead (--tiles; drawn from a generator of their own, so
the other draws of a seed are those of earlier sessions). With --random-tags P, a run on a
mesh without tags adds, with probability P, random crease tags (semi-sharp and infinitely
sharp, on chains of edges and single ones) and corner tags, also from a generator of its own. A run passes when
verify exits 0 (every bound held, watertight, balanced), is refused when the input is bad
(exit 2: e.g. a valence outside the supported range), and fails otherwise; a failing run is
printed with everything needed to repeat it, and its input is kept.

    scripts/soundness_sweep.py [--binary build/default/tools/loopbound/loopbound]
                               [--seed 1] [--runs 100] [--shared ../shared/data]
                               [--random-tags 0]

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


SHARPNESS = [0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.5, 7.0, 10.0]


def add_random_tags(rng, path):
    """Appends crease tags (chains walked along the mesh's edges, and single edges) and corner
    tags to the OBJ at `path`, 0-based as OpenSubdiv's `t` lines; returns what was added.
    Leaves a mesh that already has tags alone (None)."""
    lines = open(path, errors='replace').read().split('\n')
    if any(l.startswith('t ') for l in lines):
        return None
    count = sum(1 for l in lines if l.startswith('v '))
    neighbours = {}
    for l in lines:
        if not l.startswith('f '):
            continue
        ids = []
        for token in l.split()[1:]:
            i = int(token.split('/')[0])
            ids.append(i - 1 if i > 0 else count + i)
        for a, b in zip(ids, ids[1:] + ids[:1]):
            neighbours.setdefault(a, set()).add(b)
            neighbours.setdefault(b, set()).add(a)
    if not neighbours:
        return None
    vertices = sorted(neighbours)
    creases = {}
    for _ in range(rng.randint(1, 4)):  # chains: a feature line of one sharpness
        v, sharpness = rng.choice(vertices), rng.choice(SHARPNESS)
        for _ in range(rng.randint(1, 8)):
            w = rng.choice(sorted(neighbours[v]))
            creases[(min(v, w), max(v, w))] = sharpness
            v = w
    corners = {rng.choice(vertices): rng.choice(SHARPNESS) for _ in range(rng.randint(0, 3))}
    tags = ['t crease 2/1/0 %d %d %g' % (a, b, s) for (a, b), s in sorted(creases.items())]
    tags += ['t corner 1/1/0 %d %g' % (v, s) for v, s in sorted(corners.items())]
    open(path, 'a').write('\n' + '\n'.join(tags) + '\n')
    return {'creases': len(creases), 'corners': len(corners),
            'sharpness': sorted(set(creases.values()) | set(corners.values()))}


def main():
    args = script_args.parse(__doc__, default_runs=100, add_arguments=lambda parser: parser.add_argument(
        '--random-tags', type=float, default=0.0, metavar='P', help='probability of random crease and corner tags per run'))
    rng = random.Random(args.seed)
    candidates = meshes(args.shared)
    work = tempfile.mkdtemp(prefix='loopbound_sweep_')
    passed = refused = failed = 0
    for run in range(args.runs):
        mesh = rng.choice(candidates)
        dst = os.path.join(work, 'input.obj')
        drawn = transform(rng, mesh, dst)
        tagger = random.Random(args.seed * 1000033 + run)
        if tagger.random() < args.random_tags:
            drawn['tags'] = add_random_tags(tagger, dst)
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
