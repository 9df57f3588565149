"""WIP probe of the robust multi-phase NLP (issue 15): python scripts/robust_slack_probe.py OPTS N K [i,j,...]

OPTS: '-'-joined flags: env (the motor envelope as a constraint, no saturation before T; needs the ENV hook
removed in this commit, see the closing note), smooth / sm5 (softplus over 1e-2 / 5e-2 of the steady torque),
ex0 / ex1 (excess weight 0 / 1), nopiv (no mumps_pivot_order), mono (monotone mu), acc (acceptable tolerances).
N: intervals, K: the first K scenarios, or the scenarios i,j,... of problems/slack_robust.yaml.
"""
import sys
from softstart.ocp import robust_phases as rp
opt = sys.argv.pop(1)
extra = {"ipopt.print_level": 5, "ipopt.print_frequency_iter": 20}
if "nopiv" in opt: rp.ROBUST_OPTIONS = {"ipopt.tol": 1e-6}
if "smooth" in opt: rp.SMOOTH_MIN = 1e-2
if "sm5" in opt: rp.SMOOTH_MIN = 5e-2
if "acc" in opt: extra.update({"ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5, "ipopt.acceptable_constr_viol_tol": 1e-5, "ipopt.print_frequency_iter": 10})
if "mono" in opt: extra["ipopt.mu_strategy"] = "monotone"
if "ex0" in opt: rp.EXCESS = 0.0
if "env" in opt: rp.ENV = True
if "ex1" in opt: rp.EXCESS = 1.0
rp.ROBUST_OPTIONS = dict(rp.ROBUST_OPTIONS, **extra)

import time
from dataclasses import replace
from softstart import Problem, ocp
from softstart.starts import optimise, minmax, play_scenarios
from softstart.ocp import robust_phases as rp
pr = Problem.from_yaml("problems/slack_robust.yaml")
N = int(sys.argv[1]); K = int(sys.argv[2])
pr = replace(pr, start=replace(pr.start, N=N), scenarios=[pr.scenarios[int(i)] for i in sys.argv[3].split(",")] if len(sys.argv) > 3 else pr.scenarios[:K])
t0 = time.time()
nom = optimise(minmax(pr))
print("nominal", time.time()-t0, nom.solution.iterations, flush=True)
law = nom.solution.profile().increment_of(pr.params)
trs = play_scenarios(pr, law, pr.start.T)
ps = [sc.params for sc in pr.scenarios]
b = rp.boundaries(ps, trs, pr.start.T)
print("bounds", b, flush=True)
t0 = time.time()
tx = rp.RobustPhasedTranscription(ps, [1.0]*K, pr.start, pr.start.T, b)
print("build", time.time()-t0, tx.nw, tx.lbg.size, flush=True)
import casadi as ca
from softstart.ocp.transcription import IPOPT_OPTIONS
x0 = tx.guess(law, trs)
t0 = time.time()
try:
    sol = tx.solve(x0)
    print("solve", time.time()-t0, sol.status, sol.iterations, sol.objective, flush=True)
    for s_, tr in zip(sol.starts, sol.verify()):
        pl = s_.planned_overload()
        print({n: (round(pl[n],4), round(tr.overload(n),4)) for n in pl}, tr.switching()["breakaway_s"], s_.durations)
except Exception as e:
    print("fail", time.time()-t0, repr(e))
