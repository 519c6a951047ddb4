"""A long fuzz campaign over the public API, on demand, with a watchdog for hangs and crashes.

    python tests/fuzzing/campaign.py --calls 10000 --out /tmp/fuzz

The calls come from the same hypothesis strategies as ``tests/test_fuzz.py`` (``api.calls``),
drawn at random from ``--seed``. They run in a worker subprocess (address space capped with
``--memory-gib``, warnings as errors, as under pytest) that prints each case before running it.
The parent watches: a case that prints no outcome within ``--timeout`` seconds is a hang (the
worker is killed), a worker that dies is a crash (a signal or an abort); either way the case is
recorded and a fresh worker carries on with the next seed until ``--calls`` cases have run.

Prints the outcomes by class (see ``api.OUTCOMES``, plus ``hang`` and ``crash``) and writes
``report.json`` and, for every broken case, its source line to ``broken.txt`` in ``--out``:
each line is a reproducer (evaluate it with ``api.run``). Exits 1 when anything broke.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def worker(seed: int, calls: int, memory_gib: float) -> None:
    import resource
    import warnings

    if memory_gib > 0:
        lim = int(memory_gib * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    warnings.simplefilter("error")
    sys.path.insert(0, str(HERE.parent))
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hseed

    from fuzzing import api

    @hseed(seed)
    @settings(max_examples=calls, database=None, deadline=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(api.calls)
    def one(src: str) -> None:
        print("CASE " + json.dumps(src), flush=True)
        out = api.run(src)
        print("OUT " + json.dumps([out.kind, out.detail]), flush=True)

    one()
    print("END", flush=True)


def campaign(calls: int, seed: int, timeout: float, memory_gib: float, out: Path) -> int:
    counts: collections.Counter[str] = collections.Counter()
    broken: list[dict[str, str]] = []
    accepted: list[str] = []  # hostile inputs that passed: reviewed, not counted as broken
    done = 0
    started = time.monotonic()
    while done < calls:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--seed", str(seed),
               "--calls", str(calls - done), "--memory-gib", str(memory_gib)]  # fmt: skip
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                text=True, start_new_session=True)  # fmt: skip
        assert proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        case: str | None = None
        ended = False
        produced = 0
        while True:
            if not sel.select(timeout if case is not None else timeout * 10):
                counts["hang"] += 1
                done += 1
                broken.append({"kind": "hang", "src": case or "(worker start)", "detail": ""})
                os.killpg(proc.pid, signal.SIGKILL)
                break
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("CASE "):
                case = json.loads(line[5:])
            elif line.startswith("OUT "):
                kind, detail = json.loads(line[4:])
                counts[kind] += 1
                done += 1
                produced += 1
                if kind in ("untyped", "nonfinite"):
                    broken.append({"kind": kind, "src": case or "", "detail": detail})
                elif kind == "accepted_bad":
                    accepted.append(case or "")
                case = None
            elif line.startswith("END"):
                ended = True
        code = proc.wait()
        sel.close()
        if case is not None and not ended and code != -signal.SIGKILL:
            counts["crash"] += 1
            done += 1
            broken.append({"kind": "crash", "src": case, "detail": f"worker exit code {code}"})
        elif produced == 0 and case is None:
            print(f"the worker ran no case (exit code {code}): {' '.join(cmd)}", file=sys.stderr)
            return 2
        seed += 1  # after a hang or crash, or when a seed's cases ran out: the next seed
    elapsed = time.monotonic() - started
    out.mkdir(parents=True, exist_ok=True)
    report = {"calls": done, "seconds": round(elapsed, 1), "outcomes": dict(counts),
              "broken": broken, "accepted_bad": accepted}  # fmt: skip
    (out / "report.json").write_text(json.dumps(report, indent=2))
    (out / "broken.txt").write_text("".join(b["src"] + "\n" for b in broken))
    print(f"{done} calls in {elapsed:.0f} s")
    for kind in ("ok", "failed_run", "typed", "memory", "untyped", "nonfinite", "hang", "crash",
                 "accepted_bad"):  # fmt: skip
        k = counts.get(kind, 0)
        print(f"  {kind:<12} {k:>7}  ({100 * k / max(done, 1):.1f} %)")
    for src in accepted[:20]:
        print(f"ACCEPTED (review: a refused kind of input passed): {src}")
    for b in broken[:20]:
        print(f"BROKEN {b['kind']}: {b['src']}\n    {b['detail'][:300]}")
    return 1 if broken else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--calls", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds one case may take")
    ap.add_argument("--memory-gib", type=float, default=4.0, help="worker address-space cap")
    ap.add_argument("--out", type=Path, default=Path("fuzz-campaign"))
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a.seed, a.calls, a.memory_gib)
        return 0
    return campaign(a.calls, a.seed, a.timeout, a.memory_gib, a.out)


if __name__ == "__main__":
    sys.exit(main())
