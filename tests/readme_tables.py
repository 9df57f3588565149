"""The README's table of feedback starts, computed from the committed ``results/paper_feedback/tune`` and
``results/paper_nmpc/tune``."""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROWS = (("oracle", "each log's own optimal start (it knows the log)"),
        ("open_loop_optimal", "the nominal optimal profile, open loop"),
        ("open_loop_robust", "the robust profile, open loop"),
        ("feedback", "`tension-limit` feedback, tuned (noise, one cycle of delay)"))
LOG = "log.m_kg = 2000, log.f0 = 0.9"


def feedback_table() -> list[str]:
    """The table's lines: per start, the worst rope and boom over the nine logs, and on the 2000 kg, f0 0.9
    log its worse of rope and boom and its time to speed."""
    s = json.loads((ROOT / "results/paper_feedback/tune/summary.json").read_text(encoding="utf-8"))["tune"]
    out = ["| start | worst rope | worst boom | 2000 kg, f0 0.9: worse of rope and boom | its time to speed [s] |",
           "|---|---|---|---|---|"]
    for kind, label in ROWS:
        rows = [r[kind] for r in s["comparison"]]
        log = next(r[kind] for r in s["comparison"] if r["scenario"] == LOG)
        out.append(_row(label, rows, log))
    s = json.loads((ROOT / "results/paper_nmpc/tune/summary.json").read_text(encoding="utf-8"))["tune"]
    rows = [r["feedback"] for r in s["comparison"]]
    log = next(r["feedback"] for r in s["comparison"] if r["scenario"] == LOG)
    out.append(_row("`nmpc` feedback with an EKF of the mass (noise, one cycle of delay)", rows, log))
    return out


def shortest_robust_sentence() -> str:
    """The README's sentence on the shortest open-loop robust start within the cap, from both tune results."""
    sums = {name: json.loads((ROOT / f"results/{name}/tune/summary.json").read_text(encoding="utf-8"))["tune"]
            for name in ("paper_feedback", "paper_nmpc")}
    sr = sums["paper_feedback"]["shortest_robust"]
    slowest = {name: max(r["time_to_speed_s"] for r in s["closed_loop"]) for name, s in sums.items()}
    if sr["within_cap"]:
        head = f"The shortest open-loop robust start within the cap lasts {sr['T_s']:.3f} s."
    else:
        failed = f" (the robust NLP fails at {sr['failed']['T_s']:.3f} s)" if sr["failed"] else ""
        head = (f"No open-loop robust start of up to {sr['longer_than_T_s']:.3f} s keeps the nine logs within the cap"
                f"{failed}, so the shortest that does is longer.")
    return (f"{head} `nmpc` brings every log to speed within {slowest['paper_nmpc']:.3f} s, `tension-limit` within "
            f"{slowest['paper_feedback']:.3f} s.")


def _row(label: str, rows: list, log: dict) -> str:
    return (f"| {label} | {max(r['rope_tension_N'] for r in rows):.4f} | {max(r['boom_force_N'] for r in rows):.4f} | "
            f"{max(log['rope_tension_N'], log['boom_force_N']):.4f} | {log['time_to_speed_s']:.3f} |")


if __name__ == "__main__":
    print("\n".join(feedback_table()))
    print(shortest_robust_sentence())
