//! The floor of issue 24: gimbal_rs's two Monte Carlo workloads (5 s releases from random
//! starts on a fixed base; the default hand shake on the balanced preset) written again from
//! MODEL.md, std only, on eight lanes. `benches/floor_compare.py` feeds it gimbal_rs's own
//! inputs and compares the two. Usage:
//!
//!   gimbal_floor run <input> <output> <repeats>   run the input's samples; times to stdout
//!   gimbal_floor mf <input> <output>              M and f at the input's states
//!   gimbal_floor hand <seed> <i>...               the drawn hand of samples i (one line each)
//!   gimbal_floor parts <input>                    ns per 8-lane call of hand, rhs
//!
//! Input (whitespace-separated): `params` + 41 numbers (m2 m3 mc L1a L1b L2a L2b g c[3]
//! I2[9] I3[9] Ic[9] damping[3]), `workload release|hand`, `seed S`, `tol rtol atol t_end`,
//! `samples n` and n rows `index y0[6]`; for `mf`, `states n` and n rows `index t y[6]`
//! (index: the hand's sample number, ignored for the release).

mod engine;
mod hand;
mod lanes;
mod model;

use engine::{Counters, Job, Sample};
use lanes::{F, L};
use model::{hand_base, mass_forcing, rhs, Base, Hands, Obs, Params};
use std::hint::black_box;
use std::time::Instant;

struct Input {
    p: Params,
    hand: bool,
    job: Job,
    samples: Vec<Sample>,
    states: Vec<(u64, f64, [f64; 6])>,
}

fn read_input(path: &str) -> Input {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut w = text.split_whitespace();
    let num = |w: &mut std::str::SplitWhitespace| -> f64 {
        let s = w.next().expect("input ends early");
        s.parse().unwrap_or_else(|_| panic!("not a number: {s}"))
    };
    let mut p = None;
    let mut hand = false;
    // FLOOR_HAND=direct: every stage time's sines directly (for the phasor's gain).
    let phasor = std::env::var("FLOOR_HAND").map_or(true, |v| v != "direct");
    let mut job = Job { rtol: 1e-6, atol: 1e-9, t_end: 5.0, seed: 0, phasor };
    let mut samples = Vec::new();
    let mut states = Vec::new();
    while let Some(key) = w.next() {
        match key {
            "params" => {
                let v: Vec<f64> = (0..41).map(|_| num(&mut w)).collect();
                let arr9 = |o: usize| -> [f64; 9] { std::array::from_fn(|k| v[o + k]) };
                p = Some(Params {
                    m2: v[0],
                    m3: v[1],
                    mc: v[2],
                    l1a: v[3],
                    l1b: v[4],
                    l2a: v[5],
                    l2b: v[6],
                    g: v[7],
                    c: [v[8], v[9], v[10]],
                    i2: arr9(11),
                    i3: arr9(20),
                    ic: arr9(29),
                    damping: [v[38], v[39], v[40]],
                });
            }
            "workload" => hand = w.next() == Some("hand"),
            "seed" => job.seed = w.next().unwrap().parse().unwrap(),
            "tol" => {
                job.rtol = num(&mut w);
                job.atol = num(&mut w);
                job.t_end = num(&mut w);
            }
            "samples" => {
                let n = num(&mut w) as usize;
                for _ in 0..n {
                    let index = num(&mut w) as u64;
                    let y0 = std::array::from_fn(|_| num(&mut w));
                    samples.push(Sample { index, y0 });
                }
            }
            "states" => {
                let n = num(&mut w) as usize;
                for _ in 0..n {
                    let index = num(&mut w) as u64;
                    let t = num(&mut w);
                    let y = std::array::from_fn(|_| num(&mut w));
                    states.push((index, t, y));
                }
            }
            other => panic!("unknown input key {other}"),
        }
    }
    Input { p: p.expect("no params"), hand, job, samples, states }
}

/// This thread's time on a CPU so far (ns), from /proc/self/schedstat (Linux; 0 elsewhere):
/// the floor runs on one thread, and a loaded machine's time-sharing does not count in it.
fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(0.0)
}

fn run_once(inp: &Input, ctr: &mut Counters) -> Vec<engine::Outcome> {
    match (inp.hand, inp.p.has_inertia()) {
        (true, true) => engine::run::<true, true>(&inp.p, &inp.job, &inp.samples, ctr),
        (true, false) => engine::run::<true, false>(&inp.p, &inp.job, &inp.samples, ctr),
        (false, true) => engine::run::<false, true>(&inp.p, &inp.job, &inp.samples, ctr),
        (false, false) => engine::run::<false, false>(&inp.p, &inp.job, &inp.samples, ctr),
    }
}

fn cmd_run(args: &[String]) {
    let inp = read_input(&args[0]);
    let repeats: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(1);
    let mut best = f64::INFINITY;
    let mut times = Vec::new();
    let mut cpu = Vec::new();
    let mut outcomes = Vec::new();
    let mut ctr = Counters::default();
    for r in 0..repeats.max(1) {
        let mut c = Counters::default();
        let (t0, c0) = (Instant::now(), cpu_ns());
        let o = run_once(&inp, &mut c);
        let dt = t0.elapsed().as_secs_f64();
        times.push(dt);
        cpu.push((cpu_ns() - c0) * 1e-9);
        best = best.min(dt);
        if r == 0 {
            outcomes = o;
            ctr = c;
        }
    }
    let mut text = String::new();
    text.push_str(&format!("# index status nfev n_accepted n_rejected y[6] {}\n", engine::STAT_NAMES.join(" ")));
    for o in &outcomes {
        text.push_str(&format!("{} {} {} {} {}", o.index, o.status, o.nfev, o.nacc, o.nrej));
        for v in o.y.iter().chain(o.stats.iter()) {
            text.push_str(&format!(" {v:e}"));
        }
        text.push('\n');
    }
    std::fs::write(&args[1], text).unwrap();
    let nfev: u64 = outcomes.iter().map(|o| o.nfev).sum();
    println!(
        "{{\"samples\": {}, \"times\": {:?}, \"cpu_times\": {:?}, \"best_s\": {best:e}, \"nfev\": {nfev}, \"calls\": {{\"hand_base\": {}, \"phases_base\": {}, \"turned_base\": {}, \"rhs\": {}}}, \"attempts\": {}, \"lanes\": {L}}}",
        outcomes.len(),
        times,
        cpu,
        ctr.hand,
        ctr.phases,
        ctr.turned,
        ctr.rhs,
        ctr.attempts
    );
}

fn lanes_of(rows: &[(u64, f64, [f64; 6])]) -> (F, [F; 6]) {
    let mut t = F::splat(0.0);
    let mut y = [F::splat(0.0); 6];
    for (l, (_, tl, yl)) in rows.iter().enumerate() {
        t.0[l] = *tl;
        for c in 0..6 {
            y[c].0[l] = yl[c];
        }
    }
    (t, y)
}

fn cmd_mf(args: &[String]) {
    let inp = read_input(&args[0]);
    let mut text = String::from("# M00 M01 M02 M11 M12 M22 f0 f1 f2\n");
    let counts = hand::layout();
    for chunk in inp.states.chunks(L) {
        let mut hands = Hands::new(counts);
        if inp.hand {
            for (l, (i, _, _)) in chunk.iter().enumerate() {
                hands.load(l, &hand::draw(inp.job.seed, *i));
            }
        }
        let (t, y) = lanes_of(chunk);
        let b = if inp.hand { hand_base(&hands, t, inp.p.g) } else { Base::still(inp.p.g) };
        let k = match (inp.hand, inp.p.has_inertia()) {
            (true, true) => mass_forcing::<true, true>(&inp.p, &b, &y),
            (true, false) => mass_forcing::<true, false>(&inp.p, &b, &y),
            (false, true) => mass_forcing::<false, true>(&inp.p, &b, &y),
            (false, false) => mass_forcing::<false, false>(&inp.p, &b, &y),
        };
        for l in 0..chunk.len() {
            let v: Vec<String> = k.m.iter().chain(k.f.iter()).map(|x| format!("{:e}", x.0[l])).collect();
            text.push_str(&v.join(" "));
            text.push('\n');
        }
    }
    std::fs::write(&args[1], text).unwrap();
}

fn cmd_hand(args: &[String]) {
    let seed: u64 = args[0].parse().unwrap();
    for i in &args[1..] {
        let d = hand::draw(seed, i.parse().unwrap());
        // channel a omega phase, per term
        let mut row = Vec::new();
        for (c, terms) in d.iter().enumerate() {
            for (a, w, p) in terms {
                row.push(format!("{c} {a:e} {w:e} {p:e}"));
            }
        }
        println!("{}", row.join(" "));
    }
}

/// ns per call of the out-of-line parts on eight lanes, at the input's first states.
fn cmd_parts(args: &[String]) {
    let inp = read_input(&args[0]);
    let counts = hand::layout();
    let mut hands = Hands::new(counts);
    for l in 0..L {
        hands.load(l, &hand::draw(inp.job.seed, l as u64));
    }
    let rows: Vec<(u64, f64, [f64; 6])> =
        inp.samples.iter().take(L).map(|s| (s.index, 0.37, s.y0)).collect();
    let (t, y) = lanes_of(&rows);
    let n = 2_000_000;
    let time = |f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t0 = Instant::now();
            for _ in 0..n {
                f();
            }
            best = best.min(t0.elapsed().as_secs_f64() / n as f64 * 1e9);
        }
        best
    };
    let mut tt = t;
    let g = inp.p.g;
    let hand_ns = time(&mut || {
        tt = tt + 1e-9;
        black_box(hand_base(black_box(&hands), tt, g));
    });
    let n_terms = hands.amp.len();
    let mut ph = model::Phases::new(n_terms);
    let phases_ns = time(&mut || {
        tt = tt + 1e-9;
        black_box(model::phases_base(black_box(&hands), tt, &mut ph, g));
    });
    let mut off = model::Phases::new(n_terms);
    let mut step = F::splat(0.01);
    let turned_ns = time(&mut || {
        step = step + 1e-12;
        black_box(model::turned_base::<true, true>(black_box(&hands), &ph, step, 0.2, &mut off, g));
    });
    let b = hand_base(&hands, t, g);
    let mut obs = Obs::default();
    let p = &inp.p;
    let mut yy = y;
    let inertia = p.has_inertia();
    let rhs_ns = time(&mut || {
        yy[0] = yy[0] + 1e-12;
        let r = match (inp.hand, inertia) {
            (true, true) => rhs::<true, true, false>(p, black_box(&b), &yy, &mut obs),
            (true, false) => rhs::<true, false, false>(p, black_box(&b), &yy, &mut obs),
            (false, true) => rhs::<false, true, false>(p, black_box(&b), &yy, &mut obs),
            (false, false) => rhs::<false, false, false>(p, black_box(&b), &yy, &mut obs),
        };
        black_box(r);
    });
    println!(
        "{{\"ns_per_call\": {{\"hand_base\": {hand_ns:.2}, \"phases_base\": {phases_ns:.2}, \"turned_base\": {turned_ns:.2}, \"rhs\": {rhs_ns:.2}}}, \"lanes\": {L}}}"
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("run") => cmd_run(&args[1..]),
        Some("mf") => cmd_mf(&args[1..]),
        Some("hand") => cmd_hand(&args[1..]),
        Some("parts") => cmd_parts(&args[1..]),
        _ => {
            eprintln!("usage: gimbal_floor run|mf|hand|parts ... (see src/main.rs)");
            std::process::exit(2);
        }
    }
}
