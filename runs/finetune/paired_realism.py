#!/usr/bin/env python3
"""Paired bootstrap of two `stopgo tune --json` files made on the same sample (same data,
--scenarios and --seed): the model's own setting's per-scenario realism, A minus B."""
import json, random, sys

def per(path):
    rows = json.load(open(path))
    own = [r for r in rows if r['sampling'] == "model's own"][0]
    return own['per_scenario']

a, b = per(sys.argv[1]), per(sys.argv[2])
assert len(a) == len(b), f"different samples: {len(a)} vs {len(b)} scenarios"
d = [x - y for x, y in zip(a, b)]
rng = random.Random(7)
bs = sorted(sum(d[rng.randrange(len(d))] for _ in d) / len(d) for _ in range(10000))
print(f"realism: {sum(d) / len(d):+.4f} [{bs[250]:+.4f}, {bs[9750]:+.4f}] over {len(d)} scenes")
