//! The timing function's report has the right shape. No timing numbers are
//! asserted (machines are noisy).

use std::time::Duration;

use kite_wuji::backend::control_loop_timing;
use kite_wuji::fake::{FakeConfig, FakeHand};
use kite_wuji::od::JOINT_COUNT;

#[test]
fn timing_report_shape() {
    let fake = FakeHand::new(FakeConfig::default());
    let r = control_loop_timing(fake.transport(), 200.0, Duration::from_millis(100)).unwrap();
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
