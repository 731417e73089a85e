//! The timing function's report has the right shape. No timing numbers are
//! asserted (machines are noisy).

use std::time::Duration;

use kite_wuji::backend::{control_loop_timing, BackendError, MAX_BENCH_DURATION};
use kite_wuji::fake::{FakeConfig, FakeHand};
use kite_wuji::od::JOINT_COUNT;
use kite_wuji::safety::{wuji_right_urdf_limits, BodyLimits};

#[test]
fn timing_report_shape() {
    let fake = FakeHand::new(FakeConfig::default());
    let r = control_loop_timing(fake.transport(), &wuji_right_urdf_limits(), 200.0, Duration::from_millis(100)).unwrap();
    assert_eq!(r.rate_hz, 200.0);
    assert_eq!(r.ticks, 20);
    assert_eq!(r.applied + r.held + r.stopped, r.ticks);
    assert_eq!(r.stopped, 0, "the fake never faults here");
    assert!(r.missed_deadlines <= r.ticks);
    for p in [r.jitter, r.command_time] {
        assert!(p.p50_us >= 0.0 && p.p50_us <= p.p99_us && p.p99_us <= p.max_us, "{p:?}");
    }
    assert!(r.feedback_frames > 0);
    assert!(fake.stats().pdo_commands >= r.ticks as u64);
    // The loop stops the hand at the end.
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
    assert!(r.to_string().contains("missed deadlines"));
}

/// Rates and durations out of range are refused before the hand is touched
/// (no frame sent, no joint enabled); the limits the loop uses are the body's.
#[test]
fn bad_rates_durations_and_bodies_are_refused_before_the_hand_is_touched() {
    let limits = wuji_right_urdf_limits();
    for (rate, duration, what) in [
        (1e-30, Duration::from_millis(100), "rate_hz"),
        (0.5, Duration::from_millis(100), "rate_hz"),
        (1e9, Duration::from_millis(100), "rate_hz"),
        (f64::NAN, Duration::from_millis(100), "rate_hz"),
        (100.0, Duration::ZERO, "duration"),
        (100.0, MAX_BENCH_DURATION + Duration::from_secs(1), "duration"),
    ] {
        let fake = FakeHand::new(FakeConfig::default());
        let e = control_loop_timing(fake.transport(), &limits, rate, duration).unwrap_err();
        assert!(matches!(&e, BackendError::Config(m) if m.contains(what)), "rate {rate}, {duration:?}: {e}");
        assert_eq!(fake.stats().pdo_commands, 0, "rate {rate}, {duration:?}: commands were sent");
        assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
    }
    // A body without the hand's joints: the safety layer cannot intersect its limits.
    let fake = FakeHand::new(FakeConfig::default());
    let other = BodyLimits::new([("finger_joint".to_string(), [0.0, 0.8])]);
    let e = control_loop_timing(fake.transport(), &other, 100.0, Duration::from_millis(50)).unwrap_err();
    assert!(e.to_string().contains("finger_joint"), "{e}");
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
}
