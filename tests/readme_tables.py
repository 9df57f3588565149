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


def _row(label: str, rows: list, log: dict) -> str:
    return (f"| {label} | {max(r['rope_tension_N'] for r in rows):.4f} | {max(r['boom_force_N'] for r in rows):.4f} | "
            f"{max(log['rope_tension_N'], log['boom_force_N']):.4f} | {log['time_to_speed_s']:.3f} |")


if __name__ == "__main__":
    print("\n".join(feedback_table()))
