"""The ablation table of issue 35 from the rows' run folders (markdown on stdout)."""
import json, os, sys, time
from pathlib import Path
A = Path("/work/runs/abl")
ROWS = [("r1-bc", "clean BC baseline (5 epochs, gen2b at the cpu view)"),
        ("r2-gear-hold", "+ gear input + hold_keep 5 (5 epochs)"),
        ("r3-dagger", "+ 1 DAgger round (49 routes), 2 epochs fine-tune on labels"),
        ("r4-dart", "+ 140 DART routes (noise medium), 1 epoch fine-tune on labels")]
KEYS = ("TSR", "CR", "TR", "NTSR", "OR", "APE", "AOE", "APT")

def wall(run):
    """Training wall time: first and last metrics.csv rows' mtimes are not kept; use the
    log file's timestamps (the run folder's tb event files)."""
    m = A / run / "metrics.csv"
    return m.stat().st_mtime - (A / run / "config.json").stat().st_mtime

def fmt(s, k):
    v = s.get(k)
    return "-" if v is None else (f"{v:.3f}" if k in ("APE",) else f"{v:.2f}")

print("| row | lever | test: " + " | ".join(KEYS) + " | held-out TSR | held-out NTSR | train wall min |")
print("|---|---|" + "---|" * (len(KEYS) + 3))
for run, what in ROWS:
    t = A / run / "eval-test" / "summary.json"
    h = A / run / "eval-held" / "summary.json"
    if not t.is_file():
        continue
    s = json.loads(t.read_text())
    hs = json.loads(h.read_text()) if h.is_file() else {}
    print(f"| {run} | {what} | " + " | ".join(fmt(s, k) for k in KEYS)
          + f" | {fmt(hs, 'TSR')} | {fmt(hs, 'NTSR')} | {wall(run) / 60:.1f} |")
