"""gimbal_rs's Monte Carlo lanes against the floor: an independent, std-only Rust implementation
of the same equations and integrator (``benches/floor/``, issue 24), on the same inputs.

    python benches/floor_compare.py                  # build the floor, check, time; print a table
    python benches/floor_compare.py --json out.json  # also write the numbers

Two workloads, both 5 s at rtol = 1e-6, atol = 1e-9, on one thread, 8 lanes:

* ``release``: the 256 releases from random starts of ``_problem.mc_initial_states`` on the
  default (unbalanced, point-mass) gimbal and a fixed base, gimbal_rs's ``run_batch``;
* ``hand``: the default hand-shake study, ``monte_carlo(GimbalParams.balanced(), 256, seed=1)``
  (unpowered damping, each sample at rest in its equilibrium, the default 6-DOF hand).

gimbal_rs draws the samples (the study's table gives q0 and qd0 of each); it does not export the
hand's drawn sines, so the floor draws them from the seed as gimbal_rs does (the same ChaCha8
streams). The checks: M and f at 120 random states and times against ``gimbal_rs.mass_matrix``
and ``forcing`` (the hand's base built from the floor's draw as a ``PrescribedBase``); the drawn
hands, by ``gimbal_rs.simulate`` on them against the study's own samples; final states,
evaluation counts and statistics per sample. Then throughput (samples/s) and ns per
lane-evaluation (time over all samples' evaluations), product and floor interleaved in the same
minutes, each the minimum over its repetitions. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# numpy's OpenBLAS threads would spin beside the timed runs and take the second core (run_all.py
# runs this script as a process of its own, for the same reason).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
FLOOR = HERE / "floor"
sys.path.insert(0, str(HERE))

import _problem as pb  # noqa: E402

import gimbal_rs  # noqa: E402
from gimbal_rs import profiles  # noqa: E402
from gimbal_rs.montecarlo.study import _resolve_damping  # noqa: E402

SEED = 1
N = pb.MC_N
N_STATES = 120
TAU = 2 * math.pi


def target_dir() -> Path:
    return Path(
        os.environ.get("CARGO_TARGET_DIR") or Path(tempfile.gettempdir()) / "gimbal_rs_floor_target"
    )


def build(scalar: bool = False) -> Path:
    """Build the floor (release, for this CPU: its .cargo/config.toml) and return the binary;
    `scalar`: its one-lane build (the feature `scalar`, in a target folder of its own)."""
    cargo = shutil.which("cargo")
    if cargo is None:
        raise FileNotFoundError("cargo is not installed: the floor cannot be built")
    target = Path(f"{target_dir()}_scalar") if scalar else target_dir()
    env = {**os.environ, "CARGO_TARGET_DIR": str(target)}
    features = ["--features", "scalar"] if scalar else []
    # cwd = the floor's folder, so that its .cargo/config.toml (target-cpu=native) applies.
    subprocess.run(
        [cargo, "build", "--release", "--quiet", *features], cwd=FLOOR, env=env, check=True
    )
    return target / "release" / "gimbal_floor"


# -- inputs -----------------------------------------------------------------------------------


def floor_params(p: gimbal_rs.GimbalParams) -> list[float]:
    d = p.to_dict()
    out = [d[k] for k in ("m2", "m3", "mc", "L1a", "L1b", "L2a", "L2b", "g")]
    out += list(np.ravel(d["camera_offset"]))
    for k in ("I2", "I3", "Ic"):
        out += list(np.ravel(d[k]))
    out += list(np.ravel(d["damping"]))
    return [float(x) for x in out]


def _num(x: float) -> str:
    return repr(float(x))


def write_input(
    path: Path,
    params: gimbal_rs.GimbalParams,
    workload: str,
    y0: np.ndarray,
    index: np.ndarray,
    states: np.ndarray | None = None,
) -> None:
    lines = [
        "params " + " ".join(map(_num, floor_params(params))),
        f"workload {workload}",
        f"seed {SEED}",
        f"tol {_num(pb.RTOL)} {_num(pb.ATOL)} {_num(pb.T_END)}",
        f"samples {len(y0)}",
    ]
    lines += [f"{int(i)} " + " ".join(map(_num, y)) for i, y in zip(index, y0, strict=True)]
    if states is not None:
        lines.append(f"states {len(states)}")
        lines += [f"{int(s[0])} " + " ".join(map(_num, s[1:])) for s in states]
    path.write_text("\n".join(lines) + "\n")


def _floor_run(binary: Path, path: Path, repeats: int) -> dict[str, Any]:
    """The floor's run of the input at `path`, `repeats` passes (its timings on stdout)."""
    out = subprocess.run(
        [str(binary), "run", str(path), str(path.with_suffix(".out")), str(repeats)],
        capture_output=True,
        text=True,
        check=True,
    )
    info: dict[str, Any] = json.loads(out.stdout)
    return info


def _best(rounds: int, go: Any) -> tuple[float, float]:
    """Minimum wall and CPU time of `go()` over `rounds` calls."""
    wall = cpu = math.inf
    for _ in range(rounds):
        t0, c0 = time.perf_counter(), time.process_time()
        go()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


class Workload:
    """One workload: the product's run, its inputs for the floor, and the comparisons."""

    def __init__(self, name: str, binary: Path, tmp: Path):
        self.name = name
        self.binary = binary
        self.input = tmp / f"{name}.in"
        self.output = self.input.with_suffix(".out")
        if name == "release":
            self.params = gimbal_rs.GimbalParams()
            y = pb.mc_initial_states()
            self.y0, self.index = y, np.arange(len(y))
        else:
            self.params = _resolve_damping(gimbal_rs.GimbalParams.balanced(), "unpowered")
            r = self.product()
            cols = [f"q0_{c}" for c in ("rho", "phi", "psi")]
            cols += [f"qd0_{c}" for c in ("rho", "phi", "psi")]
            self.y0 = np.stack([r[c] for c in cols], axis=1)
            self.index = r["sample"]
        write_input(self.input, self.params, name, self.y0, self.index)

    def product(self, **kw: Any) -> Any:
        opts = {"t_end": pb.T_END, "rtol": pb.RTOL, "atol": pb.ATOL, "threads": 1, **kw}
        if self.name == "release":
            return gimbal_rs.montecarlo.run_batch(
                self.params, self.y0[:, :3], self.y0[:, 3:], **opts
            )
        return gimbal_rs.monte_carlo(gimbal_rs.GimbalParams.balanced(), N, seed=SEED, **opts)

    def floor(self, repeats: int = 1) -> dict[str, Any]:
        return _floor_run(self.binary, self.input, repeats)

    def floor_rows(self) -> tuple[np.ndarray, list[str]]:
        head = self.output.read_text().splitlines()[0].lstrip("# ").split()
        names = head[:5] + [f"y{k}" for k in range(6)] + head[6:]
        return np.loadtxt(self.output, ndmin=2), names

    # -- checks ---------------------------------------------------------------------------------

    def hand_of(self, i: int) -> gimbal_rs.PrescribedBase:
        """The floor's draw of sample i's hand, as gimbal_rs's PrescribedBase."""
        out = subprocess.run(
            [str(self.binary), "hand", str(SEED), str(int(i))],
            capture_output=True,
            text=True,
            check=True,
        )
        v = np.array(out.stdout.split(), dtype=float).reshape(-1, 4)
        chans = ("px", "py", "pz", "roll", "pitch", "yaw")
        kw = {}
        for c, name in enumerate(chans):
            t = v[v[:, 0] == c]
            kw[name] = profiles.sum_of_sines(t[:, 1], t[:, 2] / TAU, t[:, 3]) if len(t) else 0.0
        return gimbal_rs.PrescribedBase(**kw)

    def check_mf(self, rng: np.random.Generator) -> dict[str, float]:
        """Largest |floor - gimbal_rs| of M (over max |M|) and f (over max |f|, 1) at random
        states and times (and hands, for the hand workload)."""
        idx = rng.integers(0, len(self.index), N_STATES)
        t = rng.uniform(0.0, pb.T_END, N_STATES)
        q = np.column_stack(
            [
                rng.uniform(-np.pi, np.pi, N_STATES),
                rng.uniform(-1.4, 1.4, N_STATES),
                rng.uniform(-np.pi, np.pi, N_STATES),
            ]
        )
        qd = rng.uniform(-3.0, 3.0, (N_STATES, 3))
        states = np.column_stack([self.index[idx], t, q, qd])
        path = self.input.with_suffix(".mf.in")
        write_input(path, self.params, self.name, self.y0[:1], self.index[:1], states)
        out = path.with_suffix(".out")
        subprocess.run([str(self.binary), "mf", str(path), str(out)], check=True)
        got = np.loadtxt(out, ndmin=2)
        bases: dict[int, Any] = {}
        em = ef = 0.0
        for k in range(N_STATES):
            base = None
            if self.name == "hand":
                i = int(self.index[idx[k]])
                base = bases.setdefault(i, self.hand_of(i))
            m = gimbal_rs.mass_matrix(self.params, q[k], t=t[k], base=base)
            f = gimbal_rs.forcing(self.params, q[k], qd[k], t=t[k], base=base)
            mu = m[np.triu_indices(3)]
            em = max(em, float(np.abs(got[k, :6] - mu).max() / np.abs(mu).max()))
            ef = max(ef, float(np.abs(got[k, 6:] - f).max() / max(np.abs(f).max(), 1.0)))
        return {"M": em, "f": ef}

    def check_runs(self) -> dict[str, Any]:
        """Final states, evaluation counts and statistics, sample by sample."""
        r = self.product(t_eval=[pb.T_END], trajectories=True)
        yp = r.trajectories[:, -1, :6]
        rows, names = self.floor_rows()
        col = {n: k for k, n in enumerate(names)}
        yf = rows[:, col["y0"] : col["y0"] + 6]
        nf = rows[:, col["nfev"]]
        dy = np.abs(yf - yp).max(axis=1)
        same = nf == r["nfev"]
        out: dict[str, Any] = {
            "samples": len(nf),
            "nfev_floor_mean": float(nf.mean()),
            "nfev_product_mean": float(r["nfev"].mean()),
            "nfev_equal": int(same.sum()),
            "final_state_diff_median": float(np.median(dy)),
            "final_state_diff_max_equal_nfev": float(dy[same].max()) if same.any() else math.nan,
            "status_ok": int((rows[:, col["status"]] == 0).sum()),
        }
        stats = {}
        for name in names[11:]:
            if name in r.columns:
                a, b = rows[:, col[name]], r[name]
                scale = np.maximum(np.abs(b), 1e-12)
                stats[name] = float(np.median(np.abs(a - b) / scale))
        out["stats_median_rel_diff"] = stats
        if self.name == "hand":
            # The draw: gimbal_rs.simulate on the floor's sines against the study's samples.
            worst = 0.0
            for k in range(4):
                base = self.hand_of(int(self.index[k]))
                s = gimbal_rs.simulate(
                    self.params,
                    self.y0[k, :3],
                    self.y0[k, 3:],
                    (0.0, pb.T_END),
                    base=base,
                    t_eval=[pb.T_END],
                    rtol=pb.RTOL,
                    atol=pb.ATOL,
                )
                worst = max(worst, float(np.abs(np.concatenate([s.q[-1], s.qd[-1]]) - yp[k]).max()))
            out["drawn_hand_simulate_vs_study"] = worst
        return out

    def timing(self, rounds: int) -> dict[str, Any]:
        """Product and floor interleaved, `rounds` times each (each in a warm process); minimum
        times."""
        tp, tf, cp, cf = [], [], [], []
        nfev_p = float(self.product()["nfev"].sum())
        info: dict[str, Any] = {}
        for _ in range(rounds):
            t0, c0 = time.perf_counter(), time.process_time()
            self.product()
            tp.append(time.perf_counter() - t0)
            cp.append(time.process_time() - c0)
            # One warm-up run, then one timed run per round: as many timed runs as the product.
            info = self.floor(repeats=2)
            tf.append(info["times"][-1])
            cf.append(info["cpu_times"][-1])
        n = len(self.y0)
        best_p, best_f = min(tp), min(tf)
        return {
            "samples": n,
            "product_s": best_p,
            "floor_s": best_f,
            "product_per_s": n / best_p,
            "floor_per_s": n / best_f,
            "ratio": best_f / best_p,
            # CPU time (the product's process, the floor's thread): what a loaded machine's
            # time-sharing leaves out of the wall times.
            "product_cpu_s": min(cp),
            "floor_cpu_s": min(cf),
            "ratio_cpu": min(cf) / min(cp),
            "product_ns_per_lane_eval": best_p / nfev_p * 1e9,
            "floor_ns_per_lane_eval": best_f / info["nfev"] * 1e9,
            "floor_calls": {**info["calls"], "nfev": info["nfev"]},
        }

    def parts(self) -> dict[str, float]:
        out = subprocess.run(
            [str(self.binary), "parts", str(self.input)], capture_output=True, text=True, check=True
        )
        d: dict[str, float] = json.loads(out.stdout)
        return d


def split(t: dict[str, Any], parts: dict[str, Any]) -> dict[str, float]:
    """The floor's time per lane-evaluation: the hand (sines, phasor rotations and the pose),
    the kernel (M, f and the solve), and the rest (integrator, statistics, bookkeeping), from its
    call counts and the parts' own timings (a call covers 8 lanes; nfev counts
    lane-evaluations)."""
    c, ns = t["floor_calls"], parts["ns_per_call"]
    total = t["floor_ns_per_lane_eval"]
    hand = sum(c[k] * ns[k] for k in ("hand_base", "phases_base", "turned_base"))
    hand /= c["nfev"]
    kern = c["rhs"] * ns["rhs"] / c["nfev"]
    return {"total": total, "hand": hand, "kernel": kern, "rest": total - hand - kern}


def motors_on(rounds: int) -> dict[str, float]:
    """The mc_stabilised study's balanced design with the motors on (1 kHz follow-mode
    controller), 64 samples on one thread: ns per lane-evaluation, as benches/ runs it."""
    from gimbal_rs import montecarlo_cli

    cfg = montecarlo_cli.load_config("mc_stabilised")
    d = next(d for d in cfg.designs if d.label == "balanced, motors on")

    def go() -> Any:
        return gimbal_rs.monte_carlo(
            d.params,
            64,
            seed=cfg.seed,
            disturbance=cfg.disturbance,
            vary=d.vary,
            initial=cfg.initial,
            motors=d.motors,
            controller=d.controller,
            threads=1,
            **cfg.options,
        )

    nfev = float(go()["nfev"].sum())
    best, cpu = _best(rounds, go)
    return {
        "samples": 64,
        "time_s": best,
        "per_s": 64 / best,
        "ns_per_lane_eval": best / nfev * 1e9,
        "cpu_ns_per_lane_eval": cpu / nfev * 1e9,
        "mean_nfev": nfev / 64,
    }


#: Runs per timed round of the single-run (scalar) comparisons: the release repeated, and the
#: first hand-shake samples.
SCALAR_RUNS = 32


def scalar(binary: Path, hand: Workload, tmp: Path, rounds: int) -> dict[str, Any]:
    """Single runs through `simulate`, one at a time, against the floor's one-lane build on the
    same runs (issue 24's scalar rows), interleaved round by round:

    * ``release``: the benches' 5 s release (`_problem`: q0 = (0.3, 0.5, 0.2), the default
      gimbal, a fixed base, output every 0.1 s), time per run;
    * ``hand``: the first `SCALAR_RUNS` hand-shake samples (the floor's drawn hands, as
      `PrescribedBase`s), unpowered, output every 10 ms, ns per evaluation;
    * ``stabilised``: the 5 s stabilised run with the 1 kHz follow controller in the core
      (`test_bench_control`'s problem), ns per evaluation, against the floor's hand-held run.
    """
    import test_bench_control as tc

    n = SCALAR_RUNS
    rel_in = tmp / "release_scalar.in"
    write_input(rel_in, gimbal_rs.GimbalParams(), "release", np.tile(pb.Y0, (n, 1)), np.arange(n))
    hand_in = tmp / "hand_scalar.in"
    write_input(hand_in, hand.params, "hand", hand.y0[:n], hand.index[:n])
    bases = [hand.hand_of(int(i)) for i in hand.index[:n]]
    opts = {"rtol": pb.RTOL, "atol": pb.ATOL}
    t_hand = np.linspace(0.0, pb.T_END, 501)

    def release() -> list[Any]:
        return [
            gimbal_rs.simulate(gimbal_rs.GimbalParams(), pb.Q0, pb.QD0, pb.T_SPAN,
                               t_eval=pb.T_EVAL, **opts)  # fmt: skip
            for _ in range(n)
        ]

    def hands() -> list[Any]:
        return [
            gimbal_rs.simulate(hand.params, y[:3], y[3:], pb.T_SPAN, base=b, t_eval=t_hand, **opts)
            for y, b in zip(hand.y0[:n], bases, strict=True)
        ]

    def stabilised() -> Any:
        return gimbal_rs.simulate(tc.PARAMS, tc.Q0, [0, 0, 0], (0.0, tc.T_END), base=tc.BASE,
                                  t_eval=tc.T_EVAL, motors=tc.MOTOR,
                                  controller=tc._controller(tc.RATE), **tc.OPTS)  # fmt: skip

    nfev = {
        "release": sum(r.nfev for r in release()),
        "hand": sum(r.nfev for r in hands()),
        "stabilised": stabilised().nfev,
    }
    assert all(r.success for r in hands())
    best: dict[str, list[float]] = {k: [math.inf, math.inf] for k in nfev}
    fl: dict[str, list[float]] = {k: [math.inf, math.inf] for k in ("release", "hand")}
    fl_nfev = {}
    for _ in range(rounds):
        for name, go in (("release", release), ("hand", hands), ("stabilised", stabilised)):
            w, c = _best(1, go)
            best[name] = [min(best[name][0], w), min(best[name][1], c)]
        for name, path in (("release", rel_in), ("hand", hand_in)):
            # One warm-up pass, then one timed.
            info = _floor_run(binary, path, 2)
            assert info["lanes"] == 1, "the scalar floor runs one lane"
            wall, cpu = info["times"][-1], info["cpu_times"][-1]
            fl[name] = [min(fl[name][0], wall), min(fl[name][1], cpu)]
            fl_nfev[name] = info["nfev"]
    out: dict[str, Any] = {"runs": n}
    for name in ("release", "hand"):
        out[name] = {
            "product_us_per_run": best[name][0] / n * 1e6,
            "floor_us_per_run": fl[name][0] / n * 1e6,
            "product_ns_per_eval": best[name][0] / nfev[name] * 1e9,
            "floor_ns_per_eval": fl[name][0] / fl_nfev[name] * 1e9,
            "product_cpu_ns_per_eval": best[name][1] / nfev[name] * 1e9,
            "floor_cpu_ns_per_eval": fl[name][1] / fl_nfev[name] * 1e9,
            "product_nfev_per_run": nfev[name] / n,
            "floor_nfev_per_run": fl_nfev[name] / n,
        }
    out["stabilised"] = {
        "time_s": best["stabilised"][0],
        "nfev": nfev["stabilised"],
        "ns_per_eval": best["stabilised"][0] / nfev["stabilised"] * 1e9,
        "cpu_ns_per_eval": best["stabilised"][1] / nfev["stabilised"] * 1e9,
    }
    return out


def run(rounds: int = 5, quiet: bool = False) -> dict[str, Any]:
    binary = build()
    tmp = Path(tempfile.mkdtemp(prefix="gimbal_floor_"))
    rng = np.random.default_rng(24)
    res: dict[str, Any] = {"cpu_load_start": os.getloadavg(), "rounds": rounds}
    works = {}
    for name in ("release", "hand"):
        w = works[name] = Workload(name, binary, tmp)
        w.floor()
        r = {"mf": w.check_mf(rng), "runs": w.check_runs()}
        r["timing"] = w.timing(rounds)
        r["parts"] = w.parts()
        r["split"] = split(r["timing"], r["parts"])
        if name == "hand":
            r["motors_on"] = motors_on(max(1, rounds // 2))
            # the floor again, in the same minutes as the motors-on runs
            r["timing_after_motors_ns"] = (
                w.floor(repeats=3)["best_s"] / r["timing"]["floor_calls"]["nfev"] * 1e9
            )
        res[name] = r
        if not quiet:
            print(name, json.dumps(r, indent=1), flush=True)
    res["scalar"] = scalar(build(scalar=True), works["hand"], tmp, rounds)
    if not quiet:
        print("scalar", json.dumps(res["scalar"], indent=1), flush=True)
    res["cpu_load_end"] = os.getloadavg()
    return res


#: Issue 24's targets: the product's throughput over the floor's (at least), and the motors-on
#: lanes' cost per lane-evaluation over the floor's hand lanes (at most).
TARGETS = {"release": 0.5, "hand": 0.6, "motors_on": 2.0}
#: Its single-run targets: the product's cost over the one-lane floor's (at most): the release
#: through `simulate` per run, the stabilised 1 kHz run per evaluation against the floor's
#: hand-held runs.
SCALAR_TARGETS = {"release": 1.25, "stabilised": 1.25}


def scalar_markdown(sc: dict[str, Any]) -> list[str]:
    """The single-run table of a run (`scalar()`'s numbers)."""
    rel, hand, st = sc["release"], sc["hand"], sc["stabilised"]
    fh = hand["floor_ns_per_eval"]
    return [
        "",
        "Single runs, one at a time through `simulate` (Python), against the floor's one-lane "
        "build (`cargo build --features scalar`: the same code on `[f64; 1]`), "
        f"{sc['runs']} runs a round, minimum wall times (a round of the floor's is a few "
        "milliseconds, too short for its thread's CPU time, which the kernel counts by the "
        "scheduler tick):",
        "",
        "| run | floor | gimbal_rs | gimbal_rs / floor (cost) | target |",
        "| --- | ---: | ---: | ---: | ---: |",
        f"| the 5 s release (benches' `_problem`), time per run | {rel['floor_us_per_run']:.0f} µs "
        f"({rel['floor_nfev_per_run']:.0f} evaluations) | {rel['product_us_per_run']:.0f} µs "
        f"({rel['product_nfev_per_run']:.0f}) | "
        f"{rel['product_us_per_run'] / rel['floor_us_per_run']:.2f}x | "
        f"<= {SCALAR_TARGETS['release']}x |",
        f"| the same, ns per evaluation | {rel['floor_ns_per_eval']:.0f} | "
        f"{rel['product_ns_per_eval']:.0f} | "
        f"{rel['product_ns_per_eval'] / rel['floor_ns_per_eval']:.2f}x | |",
        f"| the 1 kHz stabilised run (motors, follow controller), ns per evaluation, against "
        f"the floor's hand-held runs | {fh:.0f} | {st['ns_per_eval']:.0f} "
        f"({st['time_s'] * 1e3:.1f} ms, {st['nfev']} evaluations) | "
        f"{st['ns_per_eval'] / fh:.2f}x | <= {SCALAR_TARGETS['stabilised']}x |",
        f"| the floor's hand-held runs themselves (unpowered, the default hand), ns per "
        f"evaluation | {fh:.0f} | {hand['product_ns_per_eval']:.0f} | "
        f"{hand['product_ns_per_eval'] / fh:.2f}x | |",
    ]


def markdown(res: dict[str, Any]) -> list[str]:
    """The RESULTS.md section of a run (`run()`'s numbers)."""
    rel, hand = res["release"], res["hand"]
    L = [
        "## The floor: the Monte Carlo lanes against an independent implementation (issue 24)\n",
        "`benches/floor/` is a std-only Rust implementation of MODEL.md's gimbal and the "
        "prescribed 6-DOF hand, written apart from `src/`, taking scipy RK45's steps (its "
        "initial step, error norm and step control) on 8 lanes of plain `[f64; 8]` arrays, "
        "plain IEEE arithmetic (no fused multiply-adds), built for this CPU, with per-sample "
        "statistics per accepted step; `benches/floor_compare.py` gives it gimbal_rs's own "
        "samples (the hand's sines drawn from the study's seed by gimbal_rs's ChaCha8 streams) "
        "and times both on one thread, interleaved in the same minutes (minimum of "
        f"{res.get('rounds', 5)} rounds each). Load average {res['cpu_load_start'][0]:.2f} at the "
        f"start, {res['cpu_load_end'][0]:.2f} at the end.\n",
        "| workload, one core | floor | gimbal_rs | gimbal_rs / floor (throughput) | target |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    what = {
        "release": "5 s releases from random starts, 8 lanes (`run_batch`, 256)",
        "hand": "default hand shake, balanced preset, 8 lanes (`monte_carlo`, 256)",
    }
    for name, r in (("release", rel), ("hand", hand)):
        t = r["timing"]
        L.append(
            f"| {what[name]} | {t['floor_per_s']:,.0f}/s | {t['product_per_s']:,.0f}/s | "
            f"{t['ratio']:.2f} | >= {TARGETS[name]} |"
        )
        sp = r["split"]
        L.append(
            f"| the same, ns per lane-evaluation (floor: hand + kernel + the rest) | "
            f"{sp['total']:.1f} ({sp['hand']:.1f} + {sp['kernel']:.1f} + {sp['rest']:.1f}) | "
            f"{t['product_ns_per_lane_eval']:.1f} | | |"
        )
        if "ratio_cpu" in t:
            n = t["samples"]
            L.append(
                f"| the same by CPU time (time-sharing left out) | {n / t['floor_cpu_s']:,.0f}/s "
                f"| {n / t['product_cpu_s']:,.0f}/s | {t['ratio_cpu']:.2f} | |"
            )
    mo = hand.get("motors_on")
    if mo:
        fl = hand["timing"]["floor_ns_per_lane_eval"]
        L.append(
            f"| Monte Carlo with the motors on (mc_stabilised, balanced, 1 kHz, 64), ns per "
            f"lane-evaluation, against the floor's hand lanes (no motors) | {fl:.1f} | "
            f"{mo['ns_per_lane_eval']:.1f} ({mo['per_s']:,.0f} samples/s) | "
            f"{mo['ns_per_lane_eval'] / fl:.2f}x the floor's cost | <= {TARGETS['motors_on']}x |"
        )
        t = hand["timing"]
        if "cpu_ns_per_lane_eval" in mo and "floor_cpu_s" in t:
            fc = t["floor_cpu_s"] / t["floor_calls"]["nfev"] * 1e9
            L.append(
                f"| the same by CPU time | {fc:.1f} | {mo['cpu_ns_per_lane_eval']:.1f} | "
                f"{mo['cpu_ns_per_lane_eval'] / fc:.2f}x | |"
            )
    if "scalar" in res:
        L += scalar_markdown(res["scalar"])
    L += [
        "",
        "The floor computes what gimbal_rs computes:",
        "",
        "| check | releases | hand shake |",
        "| --- | ---: | ---: |",
    ]
    a, b = rel["runs"], hand["runs"]
    L.append(
        f"| M at {N_STATES} random states and times, largest difference over the largest "
        "entry of M | "
        f"{rel['mf']['M']:.1e} | {hand['mf']['M']:.1e} |"
    )
    L.append(
        f"| f at the same states, largest difference over max(largest entry of f, 1) | "
        f"{rel['mf']['f']:.1e} | "
        f"{hand['mf']['f']:.1e} |"
    )
    L.append(
        f"| samples with the same number of evaluations | {a['nfev_equal']} of {a['samples']} | "
        f"{b['nfev_equal']} of {b['samples']} |"
    )
    L.append(
        f"| mean evaluations per sample, floor / gimbal_rs | {a['nfev_floor_mean']:.1f} / "
        f"{a['nfev_product_mean']:.1f} | {b['nfev_floor_mean']:.1f} / "
        f"{b['nfev_product_mean']:.1f} |"
    )
    L.append(
        f"| final state at 5 s, median largest difference | {a['final_state_diff_median']:.1e} "
        f"| {b['final_state_diff_median']:.1e} |"
    )
    if "drawn_hand_simulate_vs_study" in b:
        L.append(
            f"| the floor's drawn hands through gimbal_rs.simulate, against the study's "
            f"samples (largest difference) | | {b['drawn_hand_simulate_vs_study']:.1e} |"
        )
    L += [
        "",
        "The releases are chaotic (MODEL.md's unbalanced gimbal tumbles): rounding-level "
        "differences grow to the radians over 5 s in a few samples, and a few of those take "
        "another step or two. The hand-shake samples are damped and agree to rounding.",
        "",
    ]
    return L


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    res = run(a.rounds)
    print("\n".join(markdown(res)))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
