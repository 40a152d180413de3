#!/usr/bin/env python3
"""The speed-against-error table of docs/benchmarks.md from bench/speed_error's JSON lines.

    bench/summarise_speed_error.py bench/results/speed-error-N-DATE.jsonl

Undrained, the volumetric strain stays near zero, so its L2 is not shown."""
import json,sys
rows=[json.loads(l) for l in open(sys.argv[1]) if l.strip()]
print("| group | knob | CPU s | steps | peak q (kPa) | peak q error | q L2 | eps_v L2 | u L2 |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
for d in rows:
    pct=lambda k: ('%.1f%%'%(100*d[k])) if k in d else '-'
    cpu = ('%.1f'%d['cpu_s']) if 'cpu_s' in d else '(stored curve)'
    steps = ('{:,}'.format(d['steps'])) if d.get('steps') else '-'
    u = pct('u_l2') if d['group']=='undrained' else '-'
    print(f"| {d['group']} | {d['knob']}{' (2 threads)' if d.get('threads')==2 else ''} | {cpu} | {steps} | {d['peak_q_pa']/1e3:.1f} | {pct('peak_q_error')} | {pct('q_l2')} | {pct('ev_l2') if d['group']=='drained' else '-'} | {u} |")
