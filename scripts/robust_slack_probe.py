"""WIP probe of the robust multi-phase NLP (issue 15): python scripts/robust_slack_probe.py N [i,j,...] [print]

N: intervals; the scenarios i,j,... of problems/slack_robust.yaml (all by default); ``print``: Ipopt's log.
"""
import sys
import time
from dataclasses import replace

from softstart import Problem
from softstart.ocp import robust_phases as rp
from softstart.starts import minmax, optimise, play_scenarios

if "print" in sys.argv:
    rp.ROBUST_OPTIONS = dict(rp.ROBUST_OPTIONS, **{"ipopt.print_level": 5, "ipopt.print_frequency_iter": 5, "ipopt.max_iter": 150})
pr = Problem.from_yaml("problems/slack_robust.yaml")
N = int(sys.argv[1])
pick = [int(i) for i in sys.argv[2].split(",")] if len(sys.argv) > 2 and sys.argv[2] != "print" else \
    range(len(pr.scenarios))
pr = replace(pr, start=replace(pr.start, N=N), scenarios=[pr.scenarios[i] for i in pick])
t0 = time.time()
nom = optimise(minmax(pr))
print("nominal", round(time.time() - t0, 2), nom.solution.iterations, flush=True)
from softstart.ocp.phases import breakaway_force
ps = [sc.params for sc in pr.scenarios]
k = max(range(len(ps)), key=lambda i: (breakaway_force(ps[i]), -i))
first = nom if k == 0 else optimise(replace(minmax(pr), params=ps[k]))
print("guess from scenario", k, flush=True)
law = first.solution.profile().increment_of(ps[k])
trs = play_scenarios(pr, law, pr.start.T)
ps = [sc.params for sc in pr.scenarios]
b, riding = rp.boundaries(ps, trs, law, pr.start.T)
print("bounds", [(round(t, 4), m) for t, m in b], riding, flush=True)
t0 = time.time()
sol = rp.solve_robust_phased(ps, [1.0] * len(ps), pr.start, pr.start.T, law, trs)
print("solve", round(time.time() - t0, 2), sol.status, sol.iterations, sol.passes, sol.objective, flush=True)
print("bounds", [(round(t, 4), m) for t, m in sol.structure.boundaries], sol.structure.riding_at_T)
for s_, tr in zip(sol.starts, sol.verify()):
    pl = s_.planned_overload()
    print({n[:4]: (round(pl[n], 4), round(tr.overload(n), 4)) for n in pl}, tr.switching()["breakaway_s"])
