//! Property tests of the safety layer: whatever the decoder (policy) outputs —
//! NaN, inf, huge values, jumps, wrong lengths — no target that reaches the
//! device (as recorded by FakeHand) leaves the limits or moves a joint by more
//! than the per-step velocity limit. A joint that starts outside its limits is
//! the one exception: its targets go from where it is toward the range, never
//! away, until it is inside.

mod common;

use common::*;
use kite_wuji::backend::HandBackend;
use kite_wuji::fake::{FakeConfig, FakeHand};
use kite_wuji::od::JOINT_COUNT;
use kite_wuji::safety::{wuji_right_urdf_limits, Filtered, JointLimit, SafetyFilter, SafetyOutcome, GRID_TOLERANCE_RAD, WUJI_RIGHT_URDF_LIMITS_RAD};
use proptest::prelude::*;

/// One decoder output.
fn joint_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -3.0f64..3.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(f64::MAX), Just(f64::MIN), Just(1e9)],
        1 => any::<f64>(),
    ]
}

fn command() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        8 => proptest::collection::vec(joint_value(), JOINT_COUNT),
        // Mostly-finite jumps between extremes.
        3 => proptest::collection::vec(prop_oneof![Just(-50.0), Just(50.0), -2.0f64..2.0], JOINT_COUNT),
        1 => proptest::collection::vec(joint_value(), 0..40),
    ]
}

fn factory_margins() -> impl Strategy<Value = Vec<(f64, f64)>> {
    proptest::collection::vec((-0.05f64..0.3, -0.05f64..0.3), JOINT_COUNT)
}

/// How far `q` lies outside `l`, rad (0 inside).
fn outside_by(l: &JointLimit, q: f64) -> f64 {
    (l.lower_rad - q).max(q - l.upper_rad).max(0.0)
}

/// Every target is finite and inside the limits, except while a joint that
/// started outside them (`start`, the measured position) is brought back: then
/// it lies on the start's side, never farther out than the previous target.
/// No joint moves more than `max_step_rad` from one target to the next.
fn check_targets(
    targets: &[[f64; JOINT_COUNT]],
    limits: &[JointLimit; JOINT_COUNT],
    max_step_rad: f64,
    start: &[f64; JOINT_COUNT],
) -> Result<(), TestCaseError> {
    let tol = GRID_TOLERANCE_RAD;
    for i in 0..JOINT_COUNT {
        let mut entered = false;
        for (k, t) in targets.iter().enumerate() {
            prop_assert!(t[i].is_finite(), "target {k} joint {i} not finite");
            if limits[i].contains(t[i]) {
                entered = true;
                continue;
            }
            let out = outside_by(&limits[i], t[i]);
            prop_assert!(!entered, "target {k} joint {i} = {} left [{}, {}]", t[i], limits[i].lower_rad, limits[i].upper_rad);
            prop_assert!(out <= outside_by(&limits[i], start[i]) + tol, "target {k} joint {i} = {} beyond its start {}", t[i], start[i]);
            prop_assert!((t[i] < limits[i].lower_rad) == (start[i] < limits[i].lower_rad), "target {k} joint {i} crossed the range");
            if k > 0 {
                prop_assert!(out <= outside_by(&limits[i], targets[k - 1][i]) + tol, "target {k} joint {i} moved away from its range");
            }
        }
    }
    for k in 1..targets.len() {
        for i in 0..JOINT_COUNT {
            let d = (targets[k][i] - targets[k - 1][i]).abs();
            prop_assert!(d <= max_step_rad + tol, "target {k} joint {i} jumped {d} rad > {max_step_rad}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn device_never_receives_unsafe_targets(margins in factory_margins(), cmds in proptest::collection::vec(command(), 1..40)) {
        let mut fc = FakeConfig::default();
        for (i, (dlo, dhi)) in margins.iter().enumerate() {
            let (_, lo, hi) = WUJI_RIGHT_URDF_LIMITS_RAD[i];
            fc.factory_limits[i] = JointLimit { lower_rad: lo + dlo, upper_rad: hi - dhi };
            // Start outside both ranges: the safety layer ramps the joint into the intersection.
            fc.initial_positions_rad[i] = lo - 0.5;
        }
        // 1 kHz nominal and a pause of at least one period before each command, so
        // the velocity limit is exercised at its full per-step size.
        let mut cfg = fast_config();
        cfg.rate_hz = 1000.0;
        let period = std::time::Duration::from_secs_f64(1.0 / cfg.rate_hz);
        let fake = FakeHand::new(fc.clone());
        let mut b = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), cfg).unwrap();
        for c in &cmds {
            std::thread::sleep(period);
            let out = b.command(c);
            prop_assert!(!matches!(out, SafetyOutcome::Stopped(_)), "{out:?}");
        }
        let targets = fake.received_targets_rad();
        prop_assert!(targets.len() >= cmds.len());
        // Independent intersection of the configured limits (1e-8 covers the int32 round trip of the factory limits).
        for (i, l) in b.limits().iter().enumerate() {
            let (_, lo, hi) = WUJI_RIGHT_URDF_LIMITS_RAD[i];
            prop_assert!((l.lower_rad - lo.max(fc.factory_limits[i].lower_rad)).abs() < 1e-8);
            prop_assert!((l.upper_rad - hi.min(fc.factory_limits[i].upper_rad)).abs() < 1e-8);
        }
        // The farthest out the backend can have found a joint (the fake's physics may
        // already have pushed it to its factory limit).
        check_targets(&targets, b.limits(), cfg.max_velocity_rad_s / cfg.rate_hz, &fc.initial_positions_rad)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

    /// The pure filter, with arbitrary dt (including NaN, negative and huge).
    #[test]
    fn filter_output_is_safe_for_any_input(
        cmds in proptest::collection::vec((command(), prop_oneof![Just(f64::NAN), -1.0f64..1.0, Just(1e9)]), 1..60),
        vmax in 0.1f64..20.0,
    ) {
        let mut lim = [JointLimit { lower_rad: 0.0, upper_rad: 0.0 }; JOINT_COUNT];
        for (i, (_, lo, hi)) in WUJI_RIGHT_URDF_LIMITS_RAD.iter().enumerate() {
            lim[i] = JointLimit { lower_rad: *lo, upper_rad: *hi };
        }
        let dt = 0.01;
        let mut f = SafetyFilter::new(lim, vmax, dt, &[f64::NAN; JOINT_COUNT]);
        let mut out = vec![*f.last_safe_rad()];
        for (c, step_dt) in &cmds {
            match f.filter(c, *step_dt) {
                Filtered::Target { q_rad, .. } => out.push(q_rad),
                Filtered::Hold(_) => out.push(*f.last_safe_rad()),
            }
        }
        // A NaN start is replaced by the lower limit: nothing starts outside.
        check_targets(&out, &lim, vmax * dt, &std::array::from_fn(|i| lim[i].lower_rad))?;
    }
}
