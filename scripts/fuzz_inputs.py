#!/usr/bin/env python3
"""Mutation fuzzing of the readers and commands: bad input must give exit 2 (or 1), never a
signal, a hang or a partial output file.

Seeds are bundled meshes in every input format (OBJ, and PLY, OFF, ASCII and binary STL, glTF
and GLB made from data/valence_5.obj), plus the GLB files of ../shared/data when present. Each
run mutates one seed (random bytes, truncation, inserted tokens such as nan, 1e999, -1 or a
stray face, duplicated spans, changed digits) and runs `info`, `refine` (a quarter of those
with --tiles) or `uniform` on it.
A run is bad if the exit code is not 0, 1 or 2, if it takes over 60 s, or if a command that
failed left its output file. Bad inputs are kept and printed.

    scripts/fuzz_inputs.py [--binary build/default/tools/loopbound/loopbound] [--seed 1]
                           [--runs 1000] [--shared ../shared/data]

Exit code 1 if any run was bad. About 20 runs per second.
"""
import glob
import os
import random
import struct
import subprocess
import sys
import tempfile

import script_args

ROOT = script_args.ROOT
TOKENS = [b' -1 ', b'nan', b'1e999', b'\n', b'f 1 1 1\n', b'v 0 0\n', b'999999999', b'\x00', b'/', b' 0 ']


def make_seeds(binary, work, shared):
    """The seed files: data/'s OBJ files and valence_5 in every other format."""
    seeds = [os.path.join(ROOT, 'data', name) for name in ('demo.obj', 'valence_5.obj', 'open/cube_semisharp.obj')]
    source = os.path.join(ROOT, 'data', 'valence_5.obj')
    for ext in ('ply', 'gltf', 'glb'):
        out = os.path.join(work, 'seed.' + ext)
        subprocess.run([binary, 'uniform', source, '-o', out, '--levels', '0'], capture_output=True)
        if os.path.exists(out):
            seeds.append(out)
    vertices, faces = [], []
    for line in open(source):
        parts = line.split()
        if parts and parts[0] == 'v':
            vertices.append(tuple(map(float, parts[1:4])))
        elif parts and parts[0] == 'f':
            faces.append(tuple(int(p.split('/')[0]) - 1 for p in parts[1:4]))
    with open(os.path.join(work, 'seed.off'), 'w') as off:
        off.write('OFF\n%d %d 0\n' % (len(vertices), len(faces)))
        off.writelines('%.17g %.17g %.17g\n' % v for v in vertices)
        off.writelines('3 %d %d %d\n' % f for f in faces)
    with open(os.path.join(work, 'seed.stl'), 'w') as stl:
        stl.write('solid s\n')
        for f in faces:
            stl.write(' facet normal 0 0 0\n  outer loop\n')
            stl.writelines('   vertex %.17g %.17g %.17g\n' % vertices[i] for i in f)
            stl.write('  endloop\n endfacet\n')
        stl.write('endsolid s\n')
    with open(os.path.join(work, 'seed_binary.stl'), 'wb') as stl:
        stl.write(b'\0' * 80 + struct.pack('<I', len(faces)))
        for f in faces:
            stl.write(struct.pack('<3f', 0, 0, 0))
            for i in f:
                stl.write(struct.pack('<3f', *vertices[i]))
            stl.write(b'\0\0')
    seeds += [os.path.join(work, name) for name in ('seed.off', 'seed.stl', 'seed_binary.stl')]
    seeds += sorted(glob.glob(os.path.join(shared, '*.glb')))[:3]
    return seeds


def mutate(rng, data):
    n = len(data)
    kind = rng.choice(['flip', 'trunc', 'insert', 'dup', 'digits', 'many'])
    if n == 0:
        return kind, data
    if kind == 'flip':
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(n)] = rng.randrange(256)
    elif kind == 'trunc':
        data = data[:rng.randrange(n)]
    elif kind == 'insert':
        i = rng.randrange(n)
        data[i:i] = rng.choice(TOKENS)
    elif kind == 'dup':
        i = rng.randrange(n)
        data[i:i] = data[i:min(n, i + rng.randint(1, 200))]
    elif kind == 'digits':
        for _ in range(rng.randint(1, 20)):
            i = rng.randrange(n)
            if chr(data[i]).isdigit():
                data[i] = ord(rng.choice('0123456789-.e'))
    else:
        for _ in range(rng.randint(20, 200)):
            data[rng.randrange(n)] = rng.randrange(256)
    return kind, data


def main():
    args = script_args.parse(__doc__, default_runs=1000)
    rng = random.Random(args.seed)
    work = tempfile.mkdtemp(prefix='loopbound_fuzz_')
    seeds = make_seeds(args.binary, work, args.shared)
    bad = 0
    for run in range(args.runs):
        source = rng.choice(seeds)
        kind, data = mutate(rng, bytearray(open(source, 'rb').read()))
        ext = os.path.splitext(source)[1]
        path = os.path.join(work, 'input' + ext)
        open(path, 'wb').write(data)
        out = os.path.join(work, 'out.obj')
        if os.path.exists(out):
            os.remove(out)
        command = rng.choice([[args.binary, 'info', path],
                              [args.binary, 'refine', path, '-o', out, '--eps', rng.choice(['0.5%', '1%', '0.2%'])],
                              [args.binary, 'uniform', path, '-o', out, '--levels', '1']])
        # A quarter of the refine runs use the tiled refinement (their own generator, so a
        # seed's other draws are those of earlier sessions).
        if command[1] == 'refine' and random.Random(args.seed * 1000003 + run).random() < 0.25:
            command.append('--tiles')
        try:
            result = subprocess.run(command, capture_output=True, timeout=60)
            code, message = result.returncode, result.stderr.decode(errors='replace').strip().split('\n')[-1][:200]
        except subprocess.TimeoutExpired:
            code, message = 'timeout', ''
        ok = code in (0, 1, 2)
        if ok and code != 0 and os.path.exists(out):
            ok, message = False, 'output left behind: ' + message
        if not ok:
            bad += 1
            kept = os.path.join(work, 'bad_%d%s' % (run, ext))
            open(kept, 'wb').write(data)
            print('BAD run %d: exit %s, %s on %s (%s), kept as %s: %s' % (run, code, command[1], source, kind, kept, message),
                  flush=True)
    print('seed %d: %d runs, %d bad' % (args.seed, args.runs, bad))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
