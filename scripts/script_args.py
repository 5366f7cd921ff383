"""The command line shared by scripts/soundness_sweep.py and scripts/fuzz_inputs.py."""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse(doc, default_runs, add_arguments=None):
    """--binary (checked to be executable), --seed, --runs and --shared, with the repo's
    defaults, plus what `add_arguments(parser)` adds; `doc` is the script's docstring (its
    first line is the description)."""
    parser = argparse.ArgumentParser(description=doc.split('\n')[0])
    if add_arguments:
        add_arguments(parser)
    parser.add_argument('--binary', default=os.path.join(ROOT, 'build', 'default', 'tools', 'loopbound', 'loopbound'))
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--runs', type=int, default=default_runs)
    parser.add_argument('--shared', default=os.path.join(ROOT, '..', 'shared', 'data'))
    args = parser.parse_args()
    if not os.access(args.binary, os.X_OK):
        sys.exit('%s: no loopbound executable at %s (build first, or pass --binary)' % (sys.argv[0], args.binary))
    return args
