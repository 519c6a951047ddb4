"""Run every benchmark (pytest-benchmark, criterion, memory) and write one markdown report.

    python benches/run_all.py --out benches/RESULTS.md           # everything, ~5 minutes
    python benches/run_all.py --quick --out /tmp/RESULTS.md      # a short pass
    python benches/run_all.py --skip-rust --skip-memory          # Python benches only

The Python benches run in one pytest process (so gimbal_rs and its alternatives share the same
machine state), the Rust benches through ``cargo bench --bench core``, and each memory case in
its own pair of processes: a launcher starts the worker and reads the worker's peak resident size
from ``resource.getrusage(RUSAGE_CHILDREN)``. Times are medians.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PY = sys.executable


# -- machine ----------------------------------------------------------------------------------


def _cmd(*args: str) -> str:
    try:
        return subprocess.run(args, capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return "unavailable"


def machine_info() -> dict[str, str]:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy
    import scipy

    try:
        import numba

        numba_v = numba.__version__
    except ImportError:
        numba_v = "not installed"
    import gimbal_rs

    return {
        "CPU": cpu,
        "cores (os.cpu_count)": str(os.cpu_count()),
        "OS": f"{platform.system()} {platform.release()} ({platform.machine()})",
        "rustc": _cmd("rustc", "--version"),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba_v,
        "gimbal_rs": getattr(gimbal_rs, "__version__", "?"),
        "git commit": _cmd("git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"),
        "load average at start": " ".join(f"{x:.2f}" for x in os.getloadavg()),
    }


# -- Python benches ---------------------------------------------------------------------------


def run_python(quick: bool) -> dict[str, Any]:
    out = Path(tempfile.mkdtemp()) / "bench.json"
    args = [
        PY,
        "-m",
        "pytest",
        str(HERE),
        "-q",
        "-rs",
        "-p",
        "no:cacheprovider",
        f"--benchmark-json={out}",
        "--benchmark-columns=min,median,rounds",
    ]
    if quick:
        args += ["--benchmark-max-time=0.2", "--benchmark-min-rounds=3"]
    print("+", " ".join(args), flush=True)
    # numpy's OpenBLAS threads spin beside the benchmarks and take the second core from them.
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(args, cwd=ROOT, text=True, capture_output=True, env=env)
    sys.stdout.write(proc.stdout[-4000:])
    if proc.returncode not in (0,):
        sys.stderr.write(proc.stderr[-4000:])
    skipped = re.findall(r"SKIPPED \[\d+\] ([^\n]+)", proc.stdout)
    data = json.loads(out.read_text()) if out.exists() else {"benchmarks": []}
    for b in data.get("benchmarks", []):
        b.get("stats", {}).pop("data", None)  # per-round times: megabytes, not needed here
    data["skipped"] = skipped
    data["returncode"] = proc.returncode
    return data


# -- Rust benches -----------------------------------------------------------------------------


def _bench_crate() -> tuple[Path, dict[str, str]]:
    """The crate to run ``cargo bench`` in. While Cargo.toml lacks the ``[[bench]] core`` entry,
    an overlay crate in a temporary folder (symlinks to src/ and benches/) supplies it."""
    manifest = (ROOT / "Cargo.toml").read_text()
    if re.search(r'\[\[bench\]\]\s*name\s*=\s*"core"', manifest):
        return ROOT, {}
    overlay = Path(tempfile.gettempdir()) / "gimbal_rs_bench_crate"
    overlay.mkdir(exist_ok=True)
    for name in ("src", "benches"):
        link = overlay / name
        if not link.exists():
            link.symlink_to(ROOT / name)
    if (ROOT / "Cargo.lock").exists():
        shutil.copy(ROOT / "Cargo.lock", overlay / "Cargo.lock")
    (overlay / "README.md").touch()
    manifest = manifest.replace('crate-type = ["cdylib", "rlib"]', 'crate-type = ["rlib"]')
    manifest += '\n[[bench]]\nname = "core"\nharness = false\n'
    (overlay / "Cargo.toml").write_text(manifest)
    return overlay, {"CARGO_TARGET_DIR": str(overlay / "target")}


def run_rust(quick: bool) -> dict[str, Any]:
    crate, env_extra = _bench_crate()
    env = {**os.environ, **env_extra}
    target = Path(env.get("CARGO_TARGET_DIR", crate / "target"))
    crit = target / "criterion"
    if crit.exists():
        shutil.rmtree(crit)
    args = ["cargo", "bench", "--bench", "core", "--", "--noplot"]
    if quick:
        args += ["--warm-up-time", "1", "--measurement-time", "2"]
    print("+", " ".join(args), f"(in {crate})", flush=True)
    proc = subprocess.run(args, cwd=crate, env=env, text=True, capture_output=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-4000:])
        return {"error": f"cargo bench failed (exit {proc.returncode})", "rows": []}
    rows = []
    for bj in sorted(crit.glob("**/new/benchmark.json")):
        b = json.loads(bj.read_text())
        est = json.loads((bj.parent / "estimates.json").read_text())
        med = est["median"]
        rows.append(
            {
                "id": b["full_id"],
                "median_s": med["point_estimate"] * 1e-9,
                "lo_s": med["confidence_interval"]["lower_bound"] * 1e-9,
                "hi_s": med["confidence_interval"]["upper_bound"] * 1e-9,
                "throughput": b.get("throughput"),
            }
        )
    work = re.findall(r"^WORK (.+)$", proc.stderr, flags=re.M)
    return {"rows": rows, "overlay": bool(env_extra), "work": work}


# -- memory -----------------------------------------------------------------------------------

_MEM_WORKER = r"""
import sys, numpy as np
sys.path.insert(0, {benches!r})
import gimbal_rs, _problem as pb
case, n = sys.argv[1], int(sys.argv[2])
Y0 = pb.mc_initial_states(n)
p = gimbal_rs.GimbalParams()
te = np.linspace(0.0, pb.T_END, 501)
if case == "baseline":
    pass
elif case in ("loop_stats", "loop_traj"):
    keep = []
    for y in Y0:
        r = gimbal_rs.simulate(p, y[:3], y[3:], pb.T_SPAN, t_eval=te, rtol=pb.RTOL, atol=pb.ATOL)
        if case == "loop_traj":
            keep.append(np.column_stack([r.q, r.qd]))   # (501, 6) per sample
        else:
            keep.append((np.abs(r.q).max(axis=0), r.nfev))  # a few statistics per sample
elif case in ("mc_stats", "mc_traj"):
    from gimbal_rs.montecarlo import monte_carlo
    traj = case == "mc_traj"
    res = monte_carlo(gimbal_rs.GimbalParams.balanced(), n, seed=1, t_end=pb.T_END,
                      t_eval=te if traj else None, trajectories=traj)
    assert res.ok.all()
print("done")
"""

_MEM_LAUNCHER = r"""
import resource, subprocess, sys
subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


# -- the floor (issue 24) ---------------------------------------------------------------------


def run_floor(quick: bool) -> dict[str, Any]:
    """Issue 24's floor, ``benches/floor/`` (an independent std-only Rust implementation of the
    Monte Carlo lanes' work), built with cargo and timed against gimbal_rs in the same minutes
    by ``floor_compare.py``; skipped, with a message, where cargo is not installed."""
    if shutil.which("cargo") is None:
        msg = "cargo is not installed: the floor (benches/floor/) was not built or run"
        print(msg, flush=True)
        return {"skipped": msg}
    out = Path(tempfile.mkdtemp()) / "floor.json"
    rounds = "2" if quick else "5"
    args = [PY, str(HERE / "floor_compare.py"), "--rounds", rounds, "--json", str(out)]
    print("+", " ".join(args), flush=True)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(args, cwd=ROOT, text=True, capture_output=True, env=env)
    if proc.returncode != 0 or not out.exists():
        msg = f"the floor failed: {proc.stderr.strip()[-2000:]}"
        print(msg, flush=True)
        return {"skipped": msg}
    res: dict[str, Any] = json.loads(out.read_text())
    return res


def _floor_section(floor: dict[str, Any]) -> list[str]:
    if "skipped" in floor:
        return ["## The floor (issue 24)\n", f"Skipped: {floor['skipped']}.\n"]
    sys.path.insert(0, str(HERE))
    import floor_compare

    return floor_compare.markdown(floor)


def measure_memory(n: int) -> list[dict[str, Any]]:
    worker = Path(tempfile.mkdtemp()) / "mem_worker.py"
    worker.write_text(_MEM_WORKER.format(benches=str(HERE)))
    cases = [
        ("baseline", "import gimbal_rs, numpy (no run)"),
        ("loop_stats", f"{n:,} x simulate, 501 outputs each, statistics kept"),
        ("loop_traj", f"{n:,} x simulate, 501 outputs each, (q, q') trajectories kept"),
    ]
    try:
        from gimbal_rs.montecarlo import monte_carlo  # noqa: F401

        have_mc = True
    except ImportError:
        have_mc = False
    if have_mc:
        traj_mib = n * 501 * 16 * 8 / 2**20
        cases += [
            ("mc_stats", f"monte_carlo, {n:,} hand-shake samples, statistics only"),
            (
                "mc_traj",
                f"monte_carlo, {n:,} hand-shake samples, trajectories at 501 times "
                f"(the array alone: {traj_mib:.0f} MiB)",
            ),
        ]
    rows = []
    for case, what in cases:
        print(f"+ memory: {case}", flush=True)
        proc = subprocess.run(
            [PY, "-c", _MEM_LAUNCHER, PY, str(worker), case, str(n)], capture_output=True, text=True
        )
        if proc.returncode != 0:
            rows.append({"case": case, "what": what, "error": proc.stderr.strip()[-300:]})
            continue
        kib = int(proc.stdout.strip().splitlines()[-1])  # Linux: ru_maxrss in KiB
        rows.append({"case": case, "what": what, "peak_rss_mib": kib / 1024})
    if not have_mc:
        rows.append(
            {
                "case": "mc",
                "what": "gimbal_rs.monte_carlo",
                "error": "not measured: gimbal_rs.monte_carlo does not exist yet",
            }
        )
    return rows


# -- report -----------------------------------------------------------------------------------


def _t(s: float) -> str:
    if s >= 1:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.3g} ms"
    if s >= 1e-6:
        return f"{s * 1e6:.3g} µs"
    return f"{s * 1e9:.3g} ns"


def _e(x: float | None) -> str:
    return "" if x is None else f"{x:.1e}"


def _by_group(py: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for b in py.get("benchmarks", []):
        groups.setdefault(b.get("group") or "", []).append(b)
    for rows in groups.values():
        rows.sort(key=lambda b: b["stats"]["median"])
    return groups


def report(
    info: dict[str, str],
    py: dict[str, Any] | None,
    rust: dict[str, Any] | None,
    mem: list[dict[str, Any]] | None,
    floor: dict[str, Any] | None = None,
) -> tuple[str, dict[str, Any]]:
    L: list[str] = []
    key: dict[str, Any] = {}
    L.append("# gimbal_rs benchmarks\n")
    L.append(
        f"Written by `python benches/run_all.py` on {dt.datetime.now():%Y-%m-%d %H:%M}. "
        "Times are medians; ratios are each method's time over gimbal_rs's, measured in the "
        "same process. Errors are the largest joint-angle error (rad) against scipy DOP853 at "
        "rtol = atol = 1e-12.\n"
    )
    L.append("| machine | |\n| --- | --- |")
    L += [f"| {k} | {v} |" for k, v in info.items()]
    L.append("")
    if py is not None:
        g = _by_group(py)
        rel = g.get("release", [])
        ref = next((b for b in rel if b["name"] == "test_release_gimbal_rs"), None)
        t0 = ref["stats"]["median"] if ref else None
        L.append("## The 5-second release (Python)\n")
        L.append(
            "Default unbalanced gimbal, fixed level base, released from rest at "
            "q0 = (0.3, 0.5, 0.2) rad, 5 s, rtol = 1e-6, atol = 1e-9, output every 0.1 s. "
            "Every method runs the same Dormand-Prince 5(4) steps (scipy RK45's), so their "
            "errors agree; at 5 s the chaos has amplified the 1e-5 rad error at 1 s to "
            "radians, for every method alike.\n"
        )
        L.append("| method | time | × gimbal_rs | err q @ 1 s | err q @ 5 s | nfev |")
        L.append("| --- | ---: | ---: | ---: | ---: | ---: |")
        for b in rel:
            x, m = b["extra_info"], b["stats"]["median"]
            ratio = f"{m / t0:,.1f}" if t0 else ""
            L.append(
                f"| {x.get('label', b['name'])} | {_t(m)} | {ratio} | "
                f"{_e(x.get('err_q_1s'))} | {_e(x.get('err_q_5s'))} | {x.get('nfev', '')} |"
            )
            key[b["name"]] = m
        try:
            import _problem

            tu = _problem.truth_uncertainty()
            L.append(
                f"| *truth: DOP853 1e-12 vs 1e-13* | | | {_e(tu['err_q_1s'])} | "
                f"{_e(tu['err_q_5s'])} | |"
            )
        except Exception as exc:  # pragma: no cover - informational only
            L.append(f"| truth check failed: {exc} | | | | | |")
        comp = next(
            (b["extra_info"].get("compile_s") for b in rel if "compile_s" in b["extra_info"]), None
        )
        if comp is not None:
            L.append(
                f"\nnumba compile time (all functions, first call, not in the times above): "
                f"{comp:.1f} s.\n"
            )
        for grp, title, note in [
            (
                "overhead",
                "Per-call overhead (Python)",
                "A span of 1e-4 s: two steps, 14 evaluations.",
            ),
            ("rhs", "One right-hand side called from Python", ""),
        ]:
            rows = g.get(grp, [])
            if not rows:
                continue
            L.append(f"## {title}\n")
            if note:
                L.append(note + "\n")
            L.append("| what | time |\n| --- | ---: |")
            for b in rows:
                L.append(
                    f"| {b['extra_info'].get('label', b['name'])} | {_t(b['stats']['median'])} |"
                )
                key[b["name"]] = b["stats"]["median"]
            L.append("")
        for grp, title, ref_names in [
            ("monte_carlo", "Monte Carlo: 5-second releases from random starts (Python)",
             ("test_mc_gimbal_rs_run_batch[1]", "test_mc_gimbal_rs_simulate_loop[1]")),
            ("monte_carlo_hand_shake",
             "Monte Carlo: the hand-shake study (balanced preset, default hand motion, 5 s)",
             ("test_mc_gimbal_rs_monte_carlo[1]",)),
            ("monte_carlo_motors",
             "Monte Carlo with the motors on: the mc_stabilised study's balanced design (1 kHz "
             "follow-mode controller, default random hand, 5 s)",
             ("test_mc_stabilised[balanced, motors on-1-lanes]",)),
        ]:  # fmt: skip
            mc = g.get(grp, [])
            if not mc:
                continue
            L.append(f"## {title}\n")
            L.append(
                "| method | threads | samples | time | samples/s | samples/s per thread | "
                "× slower than gimbal_rs (1 thread) | mean nfev |"
            )
            L.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
            base = next((b for n in ref_names for b in mc if b["name"] == n), None)
            rate0 = base["extra_info"]["samples"] / base["stats"]["median"] if base else None
            for b in sorted(mc, key=lambda b: -b["extra_info"]["samples"] / b["stats"]["median"]):
                x, m = b["extra_info"], b["stats"]["median"]
                rate = x["samples"] / m
                key[b["name"]] = rate
                key["nfev:" + b["name"]] = x["mean_nfev"]
                ratio = f"{rate0 / rate:,.2f}" if rate0 else ""
                L.append(
                    f"| {x['label']} | {x['threads']} | {x['samples']} | {_t(m)} | "
                    f"{rate:,.0f} | {rate / x['threads']:,.0f} | {ratio} | "
                    f"{x['mean_nfev']:.0f} |"
                )
            L.append("")
        L += _vs_rust_section(g.get("monte_carlo_vs_rust", []), rust, key)
        L += _control_section(g.get("control", []), key)
        L += _mujoco_section(g.get("mujoco", []), key)
        L += _tune_section(g.get("loop", []) + g.get("tune", []), key)
        if py.get("skipped"):
            L.append("Skipped: " + "; ".join(py["skipped"]) + "\n")
    if rust is not None:
        L.append("## Rust core (criterion, `cargo bench --bench core`)\n")
        if rust.get("error"):
            L.append(rust["error"] + "\n")
        L.append("| benchmark | median | 95% interval | throughput |\n| --- | ---: | ---: | ---: |")
        for r in rust["rows"]:
            thr = ""
            if r["throughput"] and "Elements" in r["throughput"]:
                thr = f"{r['throughput']['Elements'] / r['median_s']:,.0f} samples/s"
            L.append(
                f"| {r['id']} | {_t(r['median_s'])} | {_t(r['lo_s'])} – {_t(r['hi_s'])} | {thr} |"
            )
            key["rust:" + r["id"]] = r["median_s"]
            if thr:
                key["rate:" + r["id"]] = r["throughput"]["Elements"] / r["median_s"]
        if rust.get("work"):
            L.append("\nWork per sample (one untimed pass): " + "; ".join(rust["work"]) + ".")
            for w in rust["work"]:
                m = re.match(r"(\S+): mean nfev (\d+)", w)
                if m:
                    key["work_nfev:" + m[1]] = float(m[2])
        if rust.get("overlay"):
            L.append(
                '\n(Cargo.toml has no `[[bench]] name = "core"` entry yet: run_all.py ran '
                "the benches in a temporary overlay crate that adds it.)"
            )
        L.append("")
    if mem is not None:
        L.append("## Memory: peak resident set size\n")
        L.append("| case | peak RSS |\n| --- | ---: |")
        for r in mem:
            val = f"{r['peak_rss_mib']:.0f} MiB" if "peak_rss_mib" in r else r["error"]
            L.append(f"| {r['what']} | {val} |")
        L.append("")
    if floor is not None:
        L += _floor_section(floor)
    L.append(targets_section(key))
    L.append(f"Load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}.\n")
    return "\n".join(L), key


def _rust_rates(rust: dict[str, Any] | None) -> dict[str, float]:
    rates: dict[str, float] = {}
    for r in (rust or {}).get("rows", []):
        if r["throughput"] and "Elements" in r["throughput"]:
            rates[r["id"]] = r["throughput"]["Elements"] / r["median_s"]
    return rates


def _vs_rust_section(rows: list[dict[str, Any]], rust: dict[str, Any] | None,
                     key: dict[str, Any]) -> list[str]:  # fmt: skip
    """The same study from Python and in the Rust engine alone (criterion's row of that name)."""
    if not rows:
        return []
    rates = _rust_rates(rust)
    L = ["## Monte Carlo: the same study from Python and in the Rust engine\n",
         "| study | threads | Python samples/s | Rust engine samples/s | Rust / Python |",
         "| --- | ---: | ---: | ---: | ---: |"]  # fmt: skip
    for b in rows:
        x = b["extra_info"]
        rate = x["samples"] / b["stats"]["median"]
        key[b["name"]] = rate
        rr = rates.get(x.get("rust_row", ""))
        if rr:
            key["vs_rust:" + b["name"]] = rr / rate
        rust_s, ratio = (f"{rr:,.0f}", f"{rr / rate:.2f}") if rr else ("not run", "")
        L.append(f"| {x['label']} | {x['threads']} | {rate:,.0f} | {rust_s} | {ratio} |")
    L.append("")
    return L


def _control_section(rows: list[dict[str, Any]], key: dict[str, Any]) -> list[str]:
    """Motors on: the 5 s stabilised hand-shake run, in the core and as a Python loop."""
    if not rows:
        return []
    L = ["## Motors on: a 5 s stabilised hand-shake run (Python)\n",
         "| run | time | evaluations | attitude error RMS (deg) |",
         "| --- | ---: | ---: | ---: |"]  # fmt: skip
    for b in rows:
        x, m = b["extra_info"], b["stats"]["median"]
        key[b["name"]] = m
        for n in ("nfev", "samples"):
            if x.get(n):
                key[f"{n}:" + b["name"]] = x[n]
        err = x.get("attitude_error_rms_deg")
        L.append(f"| {x.get('label', b['name'])} | {_t(m)} | {x.get('nfev', '')} | "
                 f"{'' if err is None else f'{err:.3f}'} |")  # fmt: skip
    L.append("")
    return L


def _tune_section(rows: list[dict[str, Any]], key: dict[str, Any]) -> list[str]:
    """Loop analysis and the auto-tune (benches/test_bench_loop.py, test_bench_tune.py)."""
    if not rows:
        return []
    L = ["## Loop analysis and auto-tune (Python)\n",
         "| what | time | result |", "| --- | ---: | --- |"]  # fmt: skip
    for b in rows:
        x, m = b["extra_info"], b["stats"]["median"]
        key[b["name"]] = m
        if "gain_margin_db" in x:
            got = (f"gain margin {x['gain_margin_db']:.3g} dB, phase margin "
                   f"{x['phase_margin_deg']:.3g} deg, "
                   f"bandwidth {x['bandwidth_hz']:.3g} Hz")  # fmt: skip
        elif "tuned_kp" in x:
            got = (f"kp {x['tuned_kp']:.3g}, kd {x['tuned_kd']:.3g}; jitter on fresh hands "
                   f"{x['jitter_initial_deg']:.3g} -> {x['jitter_tuned_deg']:.3g} deg "
                   f"(baseline {x['jitter_baseline_deg']:.3g}); one batch of its hands "
                   f"{_t(x['batch_seconds'])}, "
                   f"on one thread {_t(x['lane_batch_seconds'])}")  # fmt: skip
        else:
            got = ""
        L.append(f"| {x.get('label', b['name'])} | {_t(m)} | {got} |")
    L.append("")
    return L


def _mujoco_section(rows: list[dict[str, Any]], key: dict[str, Any]) -> list[str]:
    """MuJoCo's RK4 against gimbal_rs at matched accuracy (benches/test_bench_mujoco.py)."""
    rows = [b for b in rows if b["name"].startswith("test_matched_accuracy")]
    if not rows:
        return []
    L = ["## MuJoCo at matched accuracy: the balanced release, 5 s\n",
         "Each tool at the coarsest setting whose joint-angle error at 5 s is within the target "
         "(MuJoCo's RK4 by its time step, gimbal_rs by rtol); wall time per simulated second.\n",
         "| target (rad) | tool | setting | error at 5 s (rad) | ms per simulated s | "
         "x DOP853 |", "| ---: | --- | --- | ---: | ---: | ---: |"]  # fmt: skip
    per: dict[float, dict[str, tuple[float, float, float]]] = {}
    for b in rows:
        x, prm = b["extra_info"], b.get("params") or {}
        per.setdefault(float(x["target"]), {})[prm.get("tool", b["name"])] = (
            x["setting"],
            x["error"],
            b["stats"]["median"] / 5.0 * 1e3,
        )
    for target, tools in sorted(per.items(), reverse=True):
        ref = tools.get("DOP853", (0.0, 0.0, 0.0))[2]
        for tool in ("mujoco_rk4", "RK45", "DOP853"):
            if tool not in tools:
                continue
            setting, err, ms = tools[tool]
            what = (
                f"dt = {setting * 1e3:.3g} ms" if tool == "mujoco_rk4" else f"rtol = {setting:.2g}"
            )
            key[f"mujoco:{tool}:{target:g}"] = ms
            ratio = f"{ms / ref:.1f}" if ref else ""
            L.append(f"| {target:g} | {tool} | {what} | {err:.2g} | {ms:.3f} | {ratio} |")
    L.append("")
    return L


def targets_section(k: dict[str, Any]) -> str:
    """The issues' speed targets against this run (issue 9: the kernel; 10: MuJoCo; 13: motors)."""
    rows = []

    def add(what: str, got: str, target: str, ok: bool | None) -> None:
        verdict = "—" if ok is None else "met" if ok else "missed"
        rows.append(f"| {what} | {got} | {target} | {verdict} |")

    for case, goal in (("point_mass", 60.0), ("balanced_inertia", 75.0)):
        a = k.get(f"rust:terms/accel/{case}")
        if a:
            add(f"q'' per evaluation, {case.replace('_', ' ')} (criterion)", _t(a),
                f"<= {goal:.0f} ns", a * 1e9 <= goal)  # fmt: skip
    t = k.get("test_release_gimbal_rs")
    lean = k.get("rust:release_5s/core_dopri5_lean_adjugate_rhs")
    if t:
        add("simulate, 5 s release through Python, default outputs", _t(t),
            "<= 1.15 × 175 µs (the issue's hand-written code)", t <= 1.15 * 175e-6)  # fmt: skip
    if t and lean:
        # Informational: the core's own integrator on a hand-flattened right-hand side.
        add("  against the core's integrator on a hand-flattened rhs (criterion)",
            f"{t / lean:.2f}×", "—", None)  # fmt: skip
    # Issue 23: the targets are on a gimbal_rs.Model built once (the handle); the plain
    # functions, which build one per call, are shown for comparison.
    for name, goal, what in (
        ("test_overhead_gimbal_rs", None, "per-call overhead, one-step span, simulate"),
        ("test_overhead_model_simulate", 8e-6, "per-call overhead, one-step span, Model.simulate"),
        ("test_overhead_mass_and_forcing", None, "per-call overhead, mass_and_forcing"),
        ("test_overhead_model_mass_and_forcing", 2e-6,
         "per-call overhead, Model.mass_and_forcing"),
    ):  # fmt: skip
        if name in k:
            if goal is None:
                add(what, _t(k[name]), "—", None)
            else:
                add(what, _t(k[name]), f"<= {_t(goal)}", k[name] <= goal)
    r1 = k.get("test_mc_gimbal_rs_run_batch[1]")
    if r1:
        add("run_batch, 5 s releases from random starts, 1 thread", f"{r1:,.0f}/s", ">= 10,000/s",
            r1 >= 10_000)  # fmt: skip
    for name, goal, what in (
        ("test_mc_core_rs_release_from_python[1]", 1.1, "run_batch against the Rust engine"),
        (
            "test_mc_core_rs_hand_shake_from_python[1]",
            1.15,
            "monte_carlo (hand shake) against Rust run_study",
        ),
    ):
        v = k.get("vs_rust:" + name)
        if v:
            add(f"{what}, 1 thread", f"{v:.2f}×", f"<= {goal}×", v <= goal)
    for stem in ("test_mc_gimbal_rs_monte_carlo", "test_mc_core_rs_hand_shake_from_python"):
        a, b = k.get(f"{stem}[1]"), k.get(f"{stem}[2]")
        if a and b:
            add(f"two threads against one from Python ({stem[8:]})", f"{b / a:.2f}×", ">= 1.8×",
                b / a >= 1.8)  # fmt: skip
    c1 = k.get("test_control_in_the_core_1khz")
    if c1:
        add("motors on: 5 s stabilised run at 1 kHz control (issue 13)", _t(c1), "<= 5 ms",
            c1 <= 5e-3)  # fmt: skip
    # What the machine can do at best for this run: its full evaluations (each sample's restart
    # reuses M and f) at the cost of the bare kernel on a still base.
    e1 = k.get("nfev:test_control_in_the_core_1khz")
    qdd = k.get("rust:terms/accel/balanced_inertia")
    if c1 and e1 and qdd:
        full = e1 - k.get("samples:test_control_in_the_core_1khz", 0)
        add(f"  floor: its {full:,.0f} full evaluations × q'' alone ({_t(qdd)}, criterion)",
            _t(full * qdd), "—", None)  # fmt: skip
    cs = k.get("test_control_in_the_core_1khz_still_base")
    if c1 and cs:
        add("  the same run on a still base (no hand motion to evaluate)", _t(cs), "—", None)
    cc, cu = k.get("test_control_continuous"), k.get("test_control_unpowered_same_hand")
    if cc and cu:
        add("continuous-time controller against the unpowered run", f"{cc / cu:.1f}×", "<= 3×",
            cc / cu <= 3)  # fmt: skip
    ec, eu = k.get("nfev:test_control_continuous"), k.get("nfev:test_control_unpowered_same_hand")
    if cc and cu and ec and eu:
        # Informational: the closed loop's fast modes bound an explicit method's step.
        add("  of which: evaluations / cost per evaluation", f"{ec / eu:.1f}× / "
            f"{(cc / ec) / (cu / eu):.2f}×", "—", None)  # fmt: skip
    m1 = k.get("test_mc_stabilised[balanced, motors on-1-lanes]")
    if m1:
        add("Monte Carlo with motors on at 1 kHz, 1 thread (issue 13)", f"{m1:,.0f}/s",
            ">= 500/s per core", m1 >= 500)  # fmt: skip
    # At best: its evaluations at the cost of a lane evaluation of still-base releases (no hand,
    # no motors; criterion, statistics at every step, one thread).
    em = k.get("nfev:test_mc_stabilised[balanced, motors on-1-lanes]")
    rr = k.get("rate:montecarlo_5s/release_run_samples_threads/1")
    er = k.get("work_nfev:montecarlo_5s/release_run_samples")
    if m1 and em and rr and er:
        lane = 1.0 / (rr * er)
        add(f"  floor: its {em:,.0f} evaluations × a still-base release's lane evaluation "
            f"({_t(lane)})", f"{1.0 / (em * lane):,.0f}/s", "—", None)  # fmt: skip
    py = k.get("test_control_python_loop_over_1ms_chunks")
    if c1 and py:
        add("the 1 kHz run against the same loop in Python", f"{py / c1:,.0f}× faster", "—", None)
    an, tu = k.get("test_analyze_the_stabilised_loop"), k.get("test_tune_40_generations_200_hands")
    if an:
        add("one control.analyze of the stabilised loop (issue 25)", _t(an), "<= 10 ms", an <= 1e-2)
    if tu:
        add("a tune of 40 generations x 200 hands (issue 25)", _t(tu), "<= 60 s", tu <= 60)
    mj, d8 = k.get("mujoco:mujoco_rk4:1e-09"), k.get("mujoco:DOP853:1e-09")
    if mj and d8:
        add(
            "MuJoCo RK4 / DOP853 at 1e-9 rad (issue 10)", f"{mj / d8:.1f}×", ">= 20×", mj / d8 >= 20
        )
    if not rows:
        return ""
    return (
        "## Against the issues' targets\n\nThe machine has two cores: the two-thread figures "
        "mean something only when nothing else ran (see the load averages at the top).\n\n"
        "| figure | measured | target | |\n"
        "| --- | ---: | ---: | --- |\n" + "\n".join(rows) + "\n"
    )


def _with_kept(text: str, out: Path) -> str:
    """``text`` with the sections of the old report at ``out`` that were measured by hand
    (headed "(measured by hand ...)"): the runs do not remeasure them."""
    old = out.read_text() if out.exists() else ""
    kept = [sec for sec in re.split(r"(?m)^(?=## )", old) if "(measured by hand" in sec[:200]]
    return text.rstrip("\n") + "\n\n" + "".join(kept) if kept else text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    ap.add_argument("--quick", action="store_true", help="fewer rounds, shorter criterion runs")
    ap.add_argument("--skip-python", action="store_true")
    ap.add_argument("--skip-rust", action="store_true")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--skip-floor", action="store_true", help="do not build and run benches/floor/")
    ap.add_argument("--mc-n", type=int, default=10_000, help="samples in the memory runs")
    ap.add_argument("--from-json", type=Path, default=None,
                    help="write the report of an earlier run's RESULTS.json, run nothing")
    a = ap.parse_args(argv)
    if a.from_json is not None:
        old_run = json.loads(a.from_json.read_text())
        text, _ = report(
            old_run["machine"],
            old_run["python"],
            old_run["rust"],
            old_run["memory"],
            old_run.get("floor"),
        )
        a.out.write_text(_with_kept(text, a.out))
        print(f"wrote {a.out} from {a.from_json}")
        return 0
    sys.path.insert(0, str(HERE))
    info = machine_info()
    loads = []

    def phase(name: str, fn: Any, *args: Any) -> Any:
        before = os.getloadavg()[0]
        out = fn(*args)
        loads.append(f"{name} {before:.2f} → {os.getloadavg()[0]:.2f}")
        return out

    py = None if a.skip_python else phase("python", run_python, a.quick)
    rust = None if a.skip_rust else phase("rust", run_rust, a.quick)
    mem = None if a.skip_memory else phase("memory", measure_memory, a.mc_n)
    fl = None if a.skip_floor else phase("floor", run_floor, a.quick)
    # Other work on the machine shows as a 1-minute load average above what a phase itself adds
    # (about 1 for the serial benches, 2 during the two-thread ones).
    info["1-min load average per phase (start → end)"] = "; ".join(loads)
    text, key = report(info, py, rust, mem, fl)
    a.out.write_text(_with_kept(text, a.out))
    a.out.with_suffix(".json").write_text(
        json.dumps(
            {"machine": info, "python": py, "rust": rust, "memory": mem, "floor": fl},
            indent=1,
            default=str,
        )
    )
    print(f"wrote {a.out}")
    return 0 if (py is None or py.get("returncode") == 0) else 1


if __name__ == "__main__":
    raise SystemExit(main())
