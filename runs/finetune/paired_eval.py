#!/usr/bin/env python3
"""Paired bootstrap of two `stopgo eval --json --per-scenario` outputs (A minus B, the scenarios both hold): the per-scenario realism meta-metric, 10,000 resamples, seed 7."""
import json,random,sys
def per(p):
    d=json.load(open(p)); ps=d['per_scenario']
    out={}
    for r in ps:
        sid=r.get('scenario_id'); 
        m=r['metametric']
        out[sid]=m
    return d['num_scenarios'], out
na,a=per(sys.argv[1]); nb,b=per(sys.argv[2])
ids=sorted(set(a)&set(b)); d=[a[i]-b[i] for i in ids]
rng=random.Random(7); bs=sorted(sum(d[rng.randrange(len(d))] for _ in d)/len(d) for _ in range(10000))
print(f"{sys.argv[3] if len(sys.argv)>3 else ''} realism A−B {sum(d)/len(d):+.4f} [{bs[250]:+.4f}, {bs[9750]:+.4f}] over {len(d)} scenarios (A {sum(a[i] for i in ids)/len(ids):.4f}, B {sum(b[i] for i in ids)/len(ids):.4f})")
