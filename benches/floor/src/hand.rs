//! The default hand shake as gimbal_rs draws it: each component's numbers come from a ChaCha8
//! stream keyed by (seed, FNV-1a of "disturbance.<name>") and numbered by the sample, drawn in
//! the component's order (a harmonic fundamental first, then per channel its amplitude and per
//! term frequency, weight, phase). gimbal_rs does not export the drawn sines, so the floor
//! reproduces the draw; `benches/floor_compare.py` checks it by running gimbal_rs.simulate on
//! these sines and comparing with the study's own samples.

use std::f64::consts::TAU;

/// FNV-1a, 64 bit.
pub fn key_of(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.as_bytes() {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// ChaCha with 8 rounds, 256-bit key (seed, key, zeros), 64-bit block counter from 0 and the
/// sample number as the 64-bit stream (nonce): the layout of rand_chacha 0.9's
/// `ChaCha8Rng::from_seed` + `set_stream`, read as consecutive little-endian 64-bit words.
pub struct Stream {
    state: [u32; 16],
    buf: [u32; 16],
    idx: usize,
}

#[inline(always)]
fn qr(x: &mut [u32; 16], a: usize, b: usize, c: usize, d: usize) {
    x[a] = x[a].wrapping_add(x[b]);
    x[d] = (x[d] ^ x[a]).rotate_left(16);
    x[c] = x[c].wrapping_add(x[d]);
    x[b] = (x[b] ^ x[c]).rotate_left(12);
    x[a] = x[a].wrapping_add(x[b]);
    x[d] = (x[d] ^ x[a]).rotate_left(8);
    x[c] = x[c].wrapping_add(x[d]);
    x[b] = (x[b] ^ x[c]).rotate_left(7);
}

impl Stream {
    pub fn new(seed: u64, key: u64, i: u64) -> Stream {
        let state = [
            0x6170_7865,
            0x3320_646e,
            0x7962_2d32,
            0x6b20_6574,
            seed as u32,
            (seed >> 32) as u32,
            key as u32,
            (key >> 32) as u32,
            0,
            0,
            0,
            0,
            0,
            0,
            i as u32,
            (i >> 32) as u32,
        ];
        Stream {
            state,
            buf: [0; 16],
            idx: 16,
        }
    }

    fn refill(&mut self) {
        let mut x = self.state;
        for _ in 0..4 {
            qr(&mut x, 0, 4, 8, 12);
            qr(&mut x, 1, 5, 9, 13);
            qr(&mut x, 2, 6, 10, 14);
            qr(&mut x, 3, 7, 11, 15);
            qr(&mut x, 0, 5, 10, 15);
            qr(&mut x, 1, 6, 11, 12);
            qr(&mut x, 2, 7, 8, 13);
            qr(&mut x, 3, 4, 9, 14);
        }
        for k in 0..16 {
            self.buf[k] = x[k].wrapping_add(self.state[k]);
        }
        let ctr = (self.state[12] as u64 | (self.state[13] as u64) << 32).wrapping_add(1);
        self.state[12] = ctr as u32;
        self.state[13] = (ctr >> 32) as u32;
        self.idx = 0;
    }

    fn next_u64(&mut self) -> u64 {
        if self.idx >= 16 {
            self.refill();
        }
        let v = self.buf[self.idx] as u64 | (self.buf[self.idx + 1] as u64) << 32;
        self.idx += 2;
        v
    }

    /// Uniform on [0, 1) from 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

#[derive(Clone, Copy)]
enum Dist {
    Uniform(f64, f64),
    Triangular(f64, f64, f64),
}

impl Dist {
    fn sample(self, s: &mut Stream) -> f64 {
        match self {
            Dist::Uniform(lo, hi) => lo + (hi - lo) * s.uniform(),
            Dist::Triangular(lo, mode, hi) => {
                let u = s.uniform();
                if u < (mode - lo) / (hi - lo) {
                    lo + ((hi - lo) * (mode - lo) * u).sqrt()
                } else {
                    hi - ((hi - lo) * (hi - mode) * (1.0 - u)).sqrt()
                }
            }
        }
    }
}

enum Freq {
    Band(f64, f64, usize),
    Harmonics(Dist, &'static [(f64, f64)]),
}

struct Component {
    name: &'static str,
    channels: &'static [usize],
    freq: Freq,
    amplitude: Dist,
    acceleration: bool,
}

/// The default hand: tremor (6-12 Hz, acceleration amplitude), hold (2-4 Hz), walking (a gait
/// fundamental 1.7-2.2 Hz and two harmonics, on pz) and slow rotation (0.1-1 Hz).
fn default_components() -> [Component; 4] {
    let g = 9.81;
    let deg = std::f64::consts::PI / 180.0;
    [
        Component {
            name: "tremor",
            channels: &[0, 1, 2],
            freq: Freq::Band(6.0, 12.0, 3),
            amplitude: Dist::Triangular(0.0015 * g, 0.01 * g, 0.035 * g),
            acceleration: true,
        },
        Component {
            name: "hold",
            channels: &[3, 4, 5],
            freq: Freq::Band(2.0, 4.0, 3),
            amplitude: Dist::Uniform(0.1 * deg, 0.5 * deg),
            acceleration: false,
        },
        Component {
            name: "walking",
            channels: &[2],
            freq: Freq::Harmonics(Dist::Uniform(1.7, 2.2), &[(1.0, 1.0), (2.0, 0.25), (3.0, 0.1)]),
            amplitude: Dist::Uniform(0.01, 0.025),
            acceleration: false,
        },
        Component {
            name: "rotation",
            channels: &[3, 4, 5],
            freq: Freq::Band(0.1, 1.0, 2),
            amplitude: Dist::Uniform(1.0 * deg, 4.0 * deg),
            acceleration: false,
        },
    ]
}

/// One sample's hand: per channel (px, py, pz, roll, pitch, yaw) its sine terms
/// `(amplitude, angular frequency, phase)`, value `sum a sin(w t + p)`.
pub type Drawn = [Vec<(f64, f64, f64)>; 6];

pub fn draw(seed: u64, i: u64) -> Drawn {
    let mut out: Drawn = Default::default();
    for c in default_components() {
        let mut s = Stream::new(seed, key_of(&format!("disturbance.{}", c.name)), i);
        let f0 = match c.freq {
            Freq::Harmonics(d, _) => d.sample(&mut s),
            Freq::Band(..) => 0.0,
        };
        let scale = |a: f64, w: f64| if c.acceleration { a / (w * w) } else { a };
        for &ch in c.channels {
            let amp = c.amplitude.sample(&mut s);
            match c.freq {
                Freq::Band(lo, hi, n) => {
                    let mut f = vec![0.0; n];
                    let mut w = vec![0.0; n];
                    let mut p = vec![0.0; n];
                    for k in 0..n {
                        f[k] = lo + (hi - lo) * s.uniform();
                        w[k] = 0.25 + 0.75 * s.uniform();
                        p[k] = TAU * s.uniform();
                    }
                    let total: f64 = w.iter().sum();
                    for k in 0..n {
                        let om = TAU * f[k];
                        out[ch].push((scale(amp * w[k] / total, om), om, p[k]));
                    }
                }
                Freq::Harmonics(_, mult) => {
                    let total: f64 = mult.iter().map(|m| m.1).sum();
                    for &(m, r) in mult {
                        let om = TAU * f0 * m;
                        let p = TAU * s.uniform();
                        if r > 0.0 {
                            out[ch].push((scale(amp * r / total, om), om, p));
                        }
                    }
                }
            }
        }
    }
    out
}

/// The number of terms per channel of the default hand (the same for every sample).
pub fn layout() -> [usize; 6] {
    let d = draw(0, 0);
    std::array::from_fn(|c| d[c].len())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_default_hand_has_27_terms() {
        assert_eq!(super::layout(), [3, 3, 6, 5, 5, 5]);
    }
}
