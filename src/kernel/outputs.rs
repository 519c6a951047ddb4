//! The names of the motors' and the controller's outputs, and the one rule of which of them is
//! not finite: the kernel's observation (the Monte Carlo lanes), the integrator's status
//! message and `simulate`'s record all read them from here.

/// The motors' and controller's outputs of a run (the names of `ControlResult`), each with the
/// likely cause when it is not finite. A run whose state is finite but one of these is not has
/// failed at the first such time ([`Status::OutputNonFinite`](crate::Status)): `simulate`
/// checks its record (`crate::model::control::first_non_finite`), the Monte Carlo lanes the same outputs as they
/// observe them ([`non_finite_motor_output`]), so both engines give one verdict.
pub const CONTROL_OUTPUTS: [(&str, &str); 8] = [
    (
        "tau_cmd",
        "the controller's command overflowed double precision: its gains (kp, ki, kd) are too \
         large for the error, or a torque profile is",
    ),
    (
        "tau",
        "the delivered torque overflowed: give the motor a finite torque_limit or lower the gains",
    ),
    (
        "friction",
        "the friction overflowed: the joint rate or the motor's viscous or coulomb coefficient \
         is too large",
    ),
    (
        "current",
        "kt too small: the current torque / kt overflows double precision (give the motor's \
         torque constant kt in N m/A, e.g. 0.05)",
    ),
    (
        "power",
        "kt too small or resistance too large: the power R (torque / kt)^2 + torque qd \
         overflows double precision",
    ),
    (
        "attitude_error",
        "the camera's attitude error could not be computed (the state overflowed)",
    ),
    (
        "integral",
        "the controller's integrator overflowed: ki or the error is too large",
    ),
    (
        "target_yaw",
        "the controller's target heading overflowed: the handle's yaw or follow_tau is extreme",
    ),
];

/// The outputs a run with some compliant joint adds (each (n, 3)): the rotors' angles theta
/// and rates theta', and the torque each joint transmits to its link (a compliant joint's
/// spring torque; a rigid joint's delivered torque less friction and its rotor's J q'').
pub const COMPLIANCE_OUTPUTS: [&str; 3] = ["rotor_angle", "rotor_rate", "spring_torque"];

/// Index in [`CONTROL_OUTPUTS`] of the first of the motors' outputs (three each) that is not
/// finite: the command, the delivered torque, the current and the power (what the lanes
/// observe), in the order [`first_non_finite`] checks them.
pub fn non_finite_motor_output(
    cmd: &[f64; 3],
    tau: &[f64; 3],
    current: &[f64; 3],
    power: &[f64; 3],
) -> Option<usize> {
    [(0, cmd), (1, tau), (3, current), (4, power)]
        .into_iter()
        .find(|(_, v)| v.iter().any(|x| !x.is_finite()))
        .map(|(i, _)| i)
}
