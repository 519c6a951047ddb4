//! The default hand model: the components of a hand-held walk's shake (tremor, hold, walking,
//! slow rotation), with their frequency bands and amplitude laws.

use super::disturbance;
use crate::random::{self, Dist};

/// Convenience for tests and benches: the default hand shake's components.
pub fn default_components() -> Vec<disturbance::Component> {
    use disturbance::{Component, Freq, Quantity};
    let g = 9.81;
    let deg = std::f64::consts::PI / 180.0;
    let comp =
        |name: &str, channels: Vec<usize>, freq: Freq, amplitude: Dist, quantity| Component {
            key: random::key_of(&format!("disturbance.{name}")),
            name: name.into(),
            channels,
            freq,
            amplitude,
            quantity,
        };
    vec![
        comp(
            "tremor",
            vec![0, 1, 2],
            Freq::Band {
                low: 6.0,
                high: 12.0,
                terms: 3,
            },
            Dist::Triangular {
                low: 0.0015 * g,
                mode: 0.01 * g,
                high: 0.035 * g,
            },
            Quantity::Acceleration,
        ),
        comp(
            "hold",
            vec![3, 4, 5],
            Freq::Band {
                low: 2.0,
                high: 4.0,
                terms: 3,
            },
            Dist::Uniform {
                low: 0.1 * deg,
                high: 0.5 * deg,
            },
            Quantity::Displacement,
        ),
        comp(
            "walking",
            vec![2],
            Freq::Harmonics {
                fundamental: Dist::Uniform {
                    low: 1.7,
                    high: 2.2,
                },
                multiples: vec![(1.0, 1.0), (2.0, 0.25), (3.0, 0.1)],
            },
            Dist::Uniform {
                low: 0.01,
                high: 0.025,
            },
            Quantity::Displacement,
        ),
        comp(
            "rotation",
            vec![3, 4, 5],
            Freq::Band {
                low: 0.1,
                high: 1.0,
                terms: 2,
            },
            Dist::Uniform {
                low: 1.0 * deg,
                high: 4.0 * deg,
            },
            Quantity::Displacement,
        ),
    ]
}
