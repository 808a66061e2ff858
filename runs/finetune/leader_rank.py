#!/usr/bin/env python3
"""For each scene of a what-if JSON: the first follower's distance to its leader at the current step and
the leader's rank among all agents by distance (0 = nearest; SMART keeps the 8 nearest).
Usage: leader_rank.py SCENARIOS.tfrecord WHATIF.json (stdlib only: reads the protos by hand)."""
import struct,sys,json,math
def varint(b,i):
    r=0;s=0
    while True:
        c=b[i];i+=1;r|=(c&0x7f)<<s;s+=7
        if c<0x80: return r,i
def fields(b):
    i=0;out=[]
    while i<len(b):
        k,i=varint(b,i);f=k>>3;w=k&7
        if w==0: v,i=varint(b,i)
        elif w==1: v=b[i:i+8];i+=8
        elif w==5: v=b[i:i+4];i+=4
        elif w==2:
            l,i=varint(b,i);v=b[i:i+l];i+=l
        out.append((f,w,v))
    return out
def records(path):
    with open(path,'rb') as fh:
        while True:
            h=fh.read(12)
            if len(h)<12: return
            n=struct.unpack('<Q',h[:8])[0]; d=fh.read(n); fh.read(4); yield d
def scen(d):
    sid=None;cur=None;tracks=[]
    for f,w,v in fields(d):
        if f==5: sid=v.decode()
        elif f==10: cur=v
        elif f==2:
            tid=None;states=[]
            for g,w2,u in fields(v):
                if g==1: tid=u
                elif g==3:
                    st={}
                    for h,w3,x in fields(u):
                        if h in(2,3): st[h]=struct.unpack('<d',x)[0]
                        elif h==8: st['hd']=struct.unpack('<f',x)[0]
                        elif h in(9,10): st[h]=struct.unpack('<f',x)[0]
                        elif h==11: st['ok']=x
                    states.append(st)
            tracks.append((tid,states))
    return sid,cur,tracks
wi=json.load(open(sys.argv[2]))
want={p['scenario_id']:p for p in wi['methods'][0]['per_scenario']}
K=8
for d in records(sys.argv[1]):
    sid,cur,tracks=scen(d)
    if sid not in want: continue
    p=want[sid]
    ids={t[0]:t for t in tracks}
    L=ids[p['leader_id']][1][cur]; F=ids[p['follower_ids'][0]][1][cur]
    fx,fy=F[2],F[3]
    dl=math.hypot(L[2]-fx,L[3]-fy)
    ds=sorted(math.hypot(s[1][cur][2]-fx,s[1][cur][3]-fy) for s in tracks if s[1][cur].get('ok') and s[0]!=p['follower_ids'][0])
    rank=ds.index(dl) if dl in ds else -1
    v=math.hypot(F.get(9,0),F.get(10,0))
    print(sid[-12:], 'leader dist %.1f rank %d of %d within60 %d  fspeed %.1f coll %.2f resp %s'%(dl,rank,len(ds),sum(x<60 for x in ds),v,p['collision_rate'],p['response_delay_s']))
