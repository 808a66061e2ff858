#!/usr/bin/env python3
"""Paired bootstrap of two what-if JSONs: per-scenario collision and stop rates, A minus B."""
import json,sys,random
def per(f,meth,key):
    d=json.load(open(f)); m=[x for x in d['methods'] if meth is None or x['method']==meth]
    m=m[0]; return {p['scenario_id']:p[key] for p in m['per_scenario']}
a_f,a_m,b_f,b_m=sys.argv[1:5]
a_m=None if a_m=='-' else a_m; b_m=None if b_m=='-' else b_m
for key in ['collision_rate','stop_share']:
    A=per(a_f,a_m,key); B=per(b_f,b_m,key)
    ids=[i for i in A if i in B and A[i] is not None and B[i] is not None]
    d=[A[i]-B[i] for i in ids]
    rng=random.Random(7); bs=[]
    for _ in range(10000):
        s=[d[rng.randrange(len(d))] for _ in d]; bs.append(sum(s)/len(s))
    bs.sort(); print(f"{key}: {sum(d)/len(d):+.2f} [{bs[250]:+.2f}, {bs[9750]:+.2f}] over {len(d)} scenes")
