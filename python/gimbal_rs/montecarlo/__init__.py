"""Monte Carlo studies of a hand-held gimbal: many runs in the Rust core, reproducible per sample.

The question a gimbal designer asks: held by a real hand, how much does the camera move, and how
does that change with balance, damping and arm geometry? :func:`monte_carlo` answers it with
thousands of runs, each with its own hand motion, its own uncertain parameters and its own start.

Reproducibility
    Every random quantity of sample ``i`` comes from its own ChaCha8 stream keyed by
    ``(seed, what it is for)`` and numbered ``i``: sample ``i`` is the same whatever ``n``, the
    chunking, the thread count, a Dask cluster or the machine. Two designs run with the same seed
    see the same hand motions (common random numbers), which makes their comparison sharp.

Hand motion (:class:`DisturbanceModel`)
    Prescribed 6-DOF base motion built from band-limited components, each a sum of sines with
    random frequencies in its band, random phases and random amplitudes: position, velocity and
    acceleration are exact and smooth. An amplitude is the sum of the component's term
    amplitudes on one channel (displacement in m or rad, or acceleration in m/s^2 or rad/s^2), a
    bound on that channel's peak that long runs approach. The default components:

    ``tremor``
        Physiological tremor, 6-12 Hz, on the three translations; peak acceleration triangular on
        0.0015-0.035 g with its mode at 0.01 g. Physiological hand tremor has its dominant
        frequency at about 8-12 Hz with a mechanical-reflex component near 6-8 Hz (Elble &
        Koller, *Tremor*, Johns Hopkins, 1990; Raethjen et al., "Determinants of physiologic
        tremor in a large normal population", Clin. Neurophysiol. 111 (2000) 1825-1837); the
        amplitude range and mode are the figures this project's issue adopts for hand-held
        cameras, of the order measured by accelerometers on the hand in those studies.
    ``hold``
        Holding and shutter-press motion, 2-4 Hz, 0.1-0.5 degrees on roll, pitch and yaw: the
        band in which hand-held camera shake has most of its angular energy and which optical
        image stabilisers are designed for (the CIPA DC-011 image-stabilisation test standard
        models hand shake by measured angular waveforms concentrated below about 10 Hz; see also
        Xiao, Silverstein & Farrell, "Camera-motion and effective spatial resolution", ICIS 2006).
    ``walking``
        The gait: a fundamental of 1.7-2.2 Hz (the step frequency of walking; Hirasaki et al.,
        "Effects of walking velocity on vertical head and body movements during locomotion", Exp.
        Brain Res. 127 (1999) 117-130; Pozzo, Berthoz & Lefort, Exp. Brain Res. 82 (1990) 97-106)
        with its 2nd and 3rd harmonics at 0.25 and 0.1 relative amplitude, as a vertical bob of
        1-2.5 cm amplitude (2-5 cm peak to peak, the head's vertical excursion at ordinary
        walking speeds in those studies).
    ``rotation``
        Slow rotations of the hand, 0.1-1 Hz, 1-4 degrees on roll, pitch and yaw (the operator
        re-aiming and drifting).

    Every component's band, number of terms, amplitude law and channels are configurable; a
    recorded motion table (CSV of t, px, py, pz, roll, pitch, yaw) can be played instead, or
    under the components, through C2 splines (:func:`recorded_motion`).

Start and damping
    By default each sample starts at rest in its static equilibrium (:func:`gimbal_rs.equilibrium`)
    for the handle's pose at t = 0, with the joint damping of unpowered motors,
    :data:`UNPOWERED_DAMPING` = 0.002 N m s/rad per joint. That figure: an unpowered gimbal motor
    (a 28xx-size hollow-shaft BLDC, Kt about 0.1 N m/A, winding resistance about 10 ohm) whose
    driver shorts its phases brakes at Kt^2/R, about 0.001 N m s/rad; the two small ball
    bearings' friction, a few 1e-4 N m, is equivalent near 1 rad/s to a few 1e-4 N m s/rad more.
    With the camera's 0.005-0.01 kg m^2 about a joint this gives decay times of a few seconds,
    light damping as an unpowered gimbal shows when nudged. Released from an arbitrary pose
    without damping, the unbalanced gimbal tumbles instead, and a study then measures the release
    of potential energy, not the hand: possible (``initial=Initial(mode="given", ...)``,
    ``damping=None``), not the default.

Statistics per sample (computed in Rust while integrating; memory O(n))
    The headline is the camera's jitter, ``camera_jitter_rms`` and ``camera_jitter_max``: the
    angle between the lens direction and its slow drift (the direction low-passed with a 0.5 s
    time constant), which is the shake that reaches the picture. Unpowered, both a balanced and
    an unbalanced gimbal drift slowly in heading about motor 1's axis, so the change of the lens
    direction from the start (``camera_deviation_max``) saturates near 180 deg - 2 |the lens's
    elevation at rest| and ranks nothing. Then ``camera_rate_rms``, the handle's
    ``handle_rotation_max`` and ``handle_rate_rms``, ``rotation_transmission``, ``f_cam_peak``,
    the joint excursions, ``lock_index_min``, ``energy_change_max``, the integrator's
    ``nfev``, ``n_accepted``, ``n_rejected``, and ``status`` with its ``message``.
    :data:`METRICS` says what each measures, its unit in the table (SI: rad, rad/s, N, J) and
    the unit it is shown in (degrees for angles); :func:`metrics_markdown` prints it. They are
    taken at every accepted step (``stats_at="steps"``, free) or at the output times
    (``stats_at="t_eval"``). These motions can be chaotic: compare results as statistics,
    never sample by sample against another integrator.
"""

from __future__ import annotations

from ._spec import CHANNELS, STATUS
from .distributions import (
    Distribution,
    as_distribution,
    choice,
    fixed,
    lognormal,
    normal,
    triangular,
    truncnormal,
    uniform,
)
from .hand import Component, DisturbanceModel, recorded_motion
from .initial import Initial
from .layout import param_index
from .metrics import HEADLINE, METRICS, Metric, metrics_markdown
from .results import MonteCarloInterrupted, MonteCarloResult, load_parquet
from .study import UNPOWERED_DAMPING, monte_carlo, run_batch

__all__ = [
    "CHANNELS",
    "UNPOWERED_DAMPING",
    "STATUS",
    "Distribution",
    "normal",
    "uniform",
    "truncnormal",
    "lognormal",
    "triangular",
    "choice",
    "fixed",
    "as_distribution",
    "Component",
    "DisturbanceModel",
    "recorded_motion",
    "Initial",
    "MonteCarloResult",
    "MonteCarloInterrupted",
    "monte_carlo",
    "run_batch",
    "load_parquet",
    "param_index",
    "Metric",
    "METRICS",
    "HEADLINE",
    "metrics_markdown",
]
