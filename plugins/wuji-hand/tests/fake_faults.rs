//! The backend against FakeHand: init sequence, and every injected fault with
//! the runtime's reaction (hold, disable, error reported).

mod common;

use std::time::{Duration, Instant};

use common::*;
use kite_wuji::backend::{BackendError, HandBackend};
use kite_wuji::fake::{FakeConfig, FakeHand, Fault, SDO_ERR_GENERAL};
use kite_wuji::hand::{HandConfig, HandError};
use kite_wuji::od::{self, hand, joint, FirmwareVersion, JointId, JOINT_COUNT};
use kite_wuji::safety::{wuji_right_urdf_limits, HoldReason, SafetyOutcome, StopReason, GRID_TOLERANCE_RAD, WUJI_RIGHT_URDF_LIMITS_RAD};
use kite_wuji::sdo::{SdoError, SdoOp};

fn all_joint_values(fake: &FakeHand, o: od::JointObject) -> Vec<u64> {
    JointId::all().map(|j| fake.object(o.at(j)).expect("object exists").raw).collect()
}

/// Command the current safe target until the outcome is `Stopped` or `limit` passes.
fn run_until_stopped<T: kite_wuji::Transport + 'static>(b: &mut HandBackend<T>, limit: Duration) -> Option<StopReason> {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        let q = *b.last_target_rad();
        if let SafetyOutcome::Stopped(r) = b.command(&q) {
            return Some(r);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    None
}

#[test]
fn init_sequence_configures_the_device_with_all_features() {
    let (fake, b) = start();
    let info = b.hand().info().clone();
    assert_eq!(info.hand_firmware.to_string(), "3.2.0-B");
    assert_eq!(info.full_system_firmware, Some(FirmwareVersion::new(1, 2, 0, 0)));
    let f = info.features;
    assert!(f.firmware_filter && f.rpdo_directly_distribute && f.tpdo_proactively_report && f.exception_detect && f.effort_feedback);
    assert_eq!(info.product_sn.as_deref(), Some("WUJIFAKE0001"));
    assert_eq!(all_joint_values(&fake, joint::CONTROL_MODE), vec![od::CONTROL_MODE_REALTIME_FIRMWARE_FILTER as u64; JOINT_COUNT]);
    assert_eq!(all_joint_values(&fake, joint::EFFORT_LIMIT_MA), vec![1500; JOINT_COUNT]);
    assert_eq!(all_joint_values(&fake, joint::POSITION_FILTER_CUTOFF_HZ), vec![5.0f32.to_bits() as u64; JOINT_COUNT]);
    assert_eq!(fake.object(hand::RPDO_ID.id).unwrap().raw, 1);
    assert_eq!(fake.object(hand::TPDO_ID.id).unwrap().raw, 2);
    assert_eq!(fake.object(hand::PDO_INTERVAL_US.id).unwrap().raw, 1000);
    assert_eq!(fake.object(hand::PDO_ENABLED.id).unwrap().raw, 1);
    assert_eq!(fake.object(hand::RPDO_DIRECTLY_DISTRIBUTE.id).unwrap().raw, 1);
    assert_eq!(fake.object(hand::TPDO_PROACTIVELY_REPORT.id).unwrap().raw, 1);
    assert_eq!(fake.enabled_joints(), [true; JOINT_COUNT]);
    // Factory limits read back through the swapped sub-indices and sign flip.
    for (got, want) in b.factory_limits().iter().zip(fake.factory_limits()) {
        assert!((got.lower_rad - want.lower_rad).abs() < 1e-8 && (got.upper_rad - want.upper_rad).abs() < 1e-8);
    }
    // The fake's factory limits are wider than the URDF: the URDF wins.
    for (l, (_, lo, hi)) in b.limits().iter().zip(kite_wuji::safety::WUJI_RIGHT_URDF_LIMITS_RAD) {
        assert_eq!((l.lower_rad, l.upper_rad), (lo, hi));
    }
}

#[test]
fn legacy_firmware_uses_host_filter_mode_and_polls_error_codes() {
    let (fake, mut b) = start_with(FakeConfig::legacy_firmware(), fast_config());
    let f = b.hand().info().features;
    assert_eq!(f, od::Features::default());
    assert_eq!(b.hand().info().product_sn, None);
    assert_eq!(all_joint_values(&fake, joint::CONTROL_MODE), vec![od::CONTROL_MODE_REALTIME_HOST_FILTER as u64; JOINT_COUNT]);
    assert_eq!(fake.object(hand::PDO_INTERVAL_US.id).unwrap().raw, 2000);
    assert_eq!(fake.object(hand::TPDO_ID.id).unwrap().raw, 1);
    assert_eq!(fake.object(hand::TPDO_PROACTIVELY_REPORT.id).unwrap().raw, 0);
    // No error codes in TPDO 0x01: the probe polls 0x3F over SDO and still catches a critical bit.
    fake.set_error_code(2, 1 << 3);
    let r = run_until_stopped(&mut b, Duration::from_secs(2)).expect("critical error detected via SDO");
    assert!(matches!(r, StopReason::CriticalError { joint: 2, .. }), "{r:?}");
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
}

#[test]
fn too_old_firmware_is_refused() {
    let fake = FakeHand::new(FakeConfig { hand_firmware: FirmwareVersion::new(2, 9, 0, 0), ..FakeConfig::default() });
    let e = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).err().unwrap();
    assert!(matches!(e, BackendError::Hand(HandError::FirmwareTooOld { .. })), "{e}");
}

#[test]
fn effort_limit_is_clamped_to_3_5_a() {
    let mut cfg = fast_config();
    cfg.hand = HandConfig { effort_limit_a: 9.0, ..cfg.hand };
    let (fake, b) = start_with(FakeConfig::default(), cfg);
    assert_eq!(b.hand().info().effort_limit_a, 3.5);
    assert_eq!(all_joint_values(&fake, joint::EFFORT_LIMIT_MA), vec![3500; JOINT_COUNT]);
}

#[test]
fn narrower_factory_limits_win_over_the_urdf() {
    let mut fc = FakeConfig::default();
    fc.factory_limits[5].upper_rad = 0.1; // URDF says 0.37
    let (_fake, b) = start_with(fc, fast_config());
    assert!((b.limits()[5].upper_rad - 0.1).abs() < 1e-8);
}

#[test]
fn no_answer_at_connect_is_a_timeout_naming_the_object() {
    let fake = FakeHand::new(FakeConfig::default());
    fake.inject(Fault::NoAnswer);
    let t0 = Instant::now();
    let e = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).err().unwrap();
    assert!(t0.elapsed() < Duration::from_secs(2));
    match &e {
        BackendError::Hand(HandError::Sdo(SdoError::Timeout { op: SdoOp::Read, object, .. })) => {
            assert_eq!(*object, hand::FIRMWARE_VERSION.id)
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("0x5201.1 (HandFirmwareVersion)"), "{e}");
}

#[test]
fn no_answer_while_running_is_detected_by_the_probe_and_stops() {
    let (fake, mut b) = start();
    assert!(matches!(b.command(b.last_target_rad().clone().as_slice()), SafetyOutcome::Applied { .. }));
    fake.inject(Fault::NoAnswer);
    let r = run_until_stopped(&mut b, Duration::from_secs(2)).expect("silent device detected");
    assert!(matches!(r, StopReason::Disconnected { ref detail } if detail.contains("InputVoltage")), "{r:?}");
    let sent = fake.received_targets_rad().len();
    assert!(matches!(b.command(&[0.0; JOINT_COUNT]), SafetyOutcome::Stopped(_)));
    assert!(matches!(b.hold(), SafetyOutcome::Stopped(_)));
    assert_eq!(fake.received_targets_rad().len(), sent, "nothing is sent after the stop");
}

/// A device that goes silent is detected from its missing feedback stream within
/// `silent_link_timeout`, long before the probe would time out: only the commands of
/// that window are reported `Applied` without the device having been heard from.
#[test]
fn a_silent_link_is_detected_from_the_feedback_stream() {
    let mut cfg = fast_config();
    cfg.silent_link_timeout = Duration::from_millis(50);
    cfg.probe_interval = Duration::from_secs(3600); // the probe out of the way
    let (fake, mut b) = start_with(FakeConfig::default(), cfg);
    for _ in 0..5 {
        let q = *b.last_target_rad();
        // A live link answers every command: nothing earlier is unacknowledged.
        let out = b.command(&q);
        assert!(matches!(out, SafetyOutcome::Applied { unacknowledged: 0, .. }), "{out:?}");
        std::thread::sleep(Duration::from_millis(2));
    }
    fake.inject(Fault::NoAnswer);
    let t0 = Instant::now();
    let mut applied = 0;
    let reason = loop {
        let q = *b.last_target_rad();
        match b.command(&q) {
            SafetyOutcome::Applied { unacknowledged, .. } => {
                // The last command before the silence was answered; every later one is not.
                assert_eq!(unacknowledged, applied, "earlier commands reported unacknowledged");
                applied += 1;
            }
            SafetyOutcome::Stopped(r) => break r,
            SafetyOutcome::Held(_) => {}
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "the silent link was never detected");
        std::thread::sleep(Duration::from_millis(2));
    };
    let after = t0.elapsed();
    assert!(matches!(reason, StopReason::Disconnected { ref detail } if detail.contains("no feedback frame")), "{reason:?}");
    println!("silent link detected after {:.1} ms, {applied} commands applied meanwhile", 1e3 * after.as_secs_f64());
    assert!(after >= Duration::from_millis(50), "detected before the timeout: {after:?}");
}

#[test]
fn disconnect_is_reported_and_fails_safe() {
    let (fake, mut b) = start();
    fake.inject(Fault::Disconnect);
    let out = b.command(&[0.5; JOINT_COUNT]);
    assert!(matches!(out, SafetyOutcome::Stopped(StopReason::Disconnected { .. })), "{out:?}");
    assert!(matches!(b.read_state(), Err(BackendError::Stopped(StopReason::Disconnected { .. }))));
    assert!(matches!(b.command(&[0.5; JOINT_COUNT]), SafetyOutcome::Stopped(_)));
    // Status still answers from what is known, without touching the link.
    let s = b.status().unwrap();
    assert!(matches!(s.stopped, Some(StopReason::Disconnected { .. })));
}

#[test]
fn corrupt_replies_at_connect_time_out_and_while_running_stop() {
    let fake = FakeHand::new(FakeConfig::default());
    fake.inject(Fault::CorruptReplies);
    let e = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).err().unwrap();
    assert!(matches!(e, BackendError::Hand(HandError::Sdo(SdoError::Timeout { .. }))), "{e}");

    let (fake, mut b) = start();
    fake.inject(Fault::CorruptReplies);
    let r = run_until_stopped(&mut b, Duration::from_secs(2)).expect("unreadable device detected");
    assert!(matches!(r, StopReason::Disconnected { .. }));
    assert!(b.hand().link_stats().malformed_frames > 0);
}

#[test]
fn garbage_between_replies_is_dropped_and_counted() {
    let fake = FakeHand::new(FakeConfig::default());
    fake.inject(Fault::GarbageBeforeReplies);
    let mut b = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).expect("robust to garbage");
    assert!(b.hand().link_stats().malformed_frames > 0);
    let q = *b.last_target_rad();
    assert!(matches!(b.command(&q), SafetyOutcome::Applied { .. }));
    assert!(b.hand().link().last_decode_error().is_some());
}

#[test]
fn write_failure_names_the_object() {
    let fake = FakeHand::new(FakeConfig::default());
    let target = joint::CONTROL_MODE.at(JointId { finger: 1, joint: 3 });
    fake.inject(Fault::WriteFailure { object: target, code: SDO_ERR_GENERAL });
    let e = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).err().unwrap();
    assert_eq!(e, BackendError::Hand(HandError::Sdo(SdoError::WriteRejected { object: target, code: SDO_ERR_GENERAL })));
    assert!(e.to_string().contains("0x2B02.1 (ControlMode, finger(1).joint(3))"), "{e}");
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT], "init failed before enabling");
}

#[test]
fn ignored_write_fails_read_back_confirmation() {
    let fake = FakeHand::new(FakeConfig::default());
    fake.inject(Fault::IgnoreWrites { object: hand::PDO_INTERVAL_US.id });
    let e = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).err().unwrap();
    assert_eq!(e, BackendError::Hand(HandError::Sdo(SdoError::ConfirmMismatch { object: hand::PDO_INTERVAL_US.id, written: 1000, read_back: 2000 })));
}

#[test]
fn warning_error_bits_are_reported_and_the_hand_keeps_running() {
    let (fake, mut b) = start();
    fake.set_error_code(3, 1 << 13); // overtemperature
    let mut warned = false;
    for _ in 0..20 {
        let q = *b.last_target_rad();
        match b.command(&q) {
            SafetyOutcome::Applied { warning_joints, .. } if warning_joints & (1 << 3) != 0 => {
                warned = true;
                break;
            }
            SafetyOutcome::Applied { .. } => {}
            other => panic!("{other:?}"),
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(warned);
    let s = b.status().unwrap();
    assert!(s.enabled && s.stopped.is_none());
    assert_eq!(s.joint_errors.len(), 1);
    assert_eq!(s.joint_errors[0].urdf_name, "right_finger1_joint4");
    assert_eq!(s.joint_errors[0].bits[0].name, "overtemperature");
    assert_eq!(fake.enabled_joints(), [true; JOINT_COUNT]);
}

#[test]
fn critical_error_bits_disable_the_hand() {
    for (bit, name) in [(0, "ADC failure"), (3, "encoder1 communication fault"), (7, "transmission slip"), (14, "board info invalid")] {
        let (fake, mut b) = start();
        fake.set_error_code(10, 1 << bit | 1 << 13);
        let r = run_until_stopped(&mut b, Duration::from_secs(2)).expect("critical error stops");
        match r {
            StopReason::CriticalError { joint, names, .. } => {
                assert_eq!(joint, 10);
                assert_eq!(names, vec![name]);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT], "bit {bit}: all joints disabled");
        let sent = fake.received_targets_rad().len();
        assert!(matches!(b.command(&[0.3; JOINT_COUNT]), SafetyOutcome::Stopped(StopReason::CriticalError { .. })));
        assert_eq!(fake.received_targets_rad().len(), sent);
    }
}

#[test]
fn out_of_limit_targets_never_reach_the_device() {
    let (fake, mut b) = start();
    for k in 0..50 {
        let v = if k % 2 == 0 { 10.0 } else { -10.0 };
        let out = b.command(&[v; JOINT_COUNT]);
        assert!(matches!(out, SafetyOutcome::Applied { clamped_joints, .. } if clamped_joints == (1 << JOINT_COUNT) - 1), "{out:?}");
    }
    assert_eq!(fake.stats().out_of_limit_targets, 0);
    for t in fake.received_targets_rad() {
        for (q, l) in t.iter().zip(b.limits()) {
            assert!(*q >= l.lower_rad - 1e-8 && *q <= l.upper_rad + 1e-8);
        }
    }
}

#[test]
fn a_joint_measured_outside_its_limits_is_flagged_and_not_commanded() {
    let (fake, mut b) = start();
    fake.inject(Fault::PositionOffset { joint: 6, offset_rad: 3.0 });
    let s = b.read_state().unwrap();
    assert_ne!(s.outside_limits_joints & (1 << 6), 0);
    // Targets stay inside the limits regardless of the bogus measurement, and the joint
    // measured outside is not commanded: its last safe target is sent again.
    let before = *b.last_target_rad();
    let mut q = before;
    for (i, v) in q.iter_mut().enumerate() {
        *v = b.limits()[i].clamp(*v + 0.01);
    }
    let out = b.command(&q);
    assert!(matches!(out, SafetyOutcome::Applied { frozen_joints, .. } if frozen_joints == 1 << 6), "{out:?}");
    let last = *fake.received_targets_rad().last().unwrap();
    assert!(b.limits()[6].contains(last[6]));
    assert_eq!(last[6], before[6], "the joint measured outside its limits was commanded");
    assert_ne!(last[5], before[5], "the other joints still follow their commands");
    // Measured back inside: commanded again.
    fake.clear_faults();
    let s = b.read_state().unwrap();
    assert_eq!(s.outside_limits_joints, 0);
    let out = b.command(&q);
    assert!(matches!(out, SafetyOutcome::Applied { frozen_joints: 0, .. }), "{out:?}");
    assert_ne!(fake.received_targets_rad().last().unwrap()[6], before[6]);
}

/// A joint found outside its limits at start (between the body's limit and the
/// wider factory limit) is held where it is, then brought into its range at the
/// velocity limit, one step per command, never in one jump.
#[test]
fn a_joint_starting_outside_its_limits_is_brought_back_at_the_rate_limit() {
    let j = 4;
    let (_, lo, _) = WUJI_RIGHT_URDF_LIMITS_RAD[j];
    let mut fc = FakeConfig::default();
    fc.factory_limits[j].lower_rad = lo - 0.3;
    fc.initial_positions_rad[j] = lo - 0.19;
    let cfg = fast_config(); // 100 Hz, 2 rad/s: 0.02 rad per command
    let step = cfg.max_velocity_rad_s / cfg.rate_hz;
    let (fake, mut b) = start_with(fc, cfg);
    let first = fake.received_targets_rad()[0][j];
    assert!((first - (lo - 0.19)).abs() < 1e-6, "the first target is where the joint is ({first}), not its limit {lo}");
    let mid: Vec<f64> = b.limits().iter().map(|l| 0.5 * (l.lower_rad + l.upper_rad)).collect();
    let mut recovering = Vec::new();
    for _ in 0..14 {
        std::thread::sleep(Duration::from_millis(10));
        let _ = b.read_state().unwrap(); // measured outside: flagged, yet brought back, not frozen
        match b.command(&mid) {
            SafetyOutcome::Applied { recovering_joints, frozen_joints, .. } => {
                if recovering_joints & (1 << j) != 0 {
                    assert_eq!(frozen_joints & (1 << j), 0, "the recovering joint was frozen");
                }
                recovering.push(recovering_joints & (1 << j) != 0);
            }
            out => panic!("{out:?}"),
        }
    }
    let targets: Vec<f64> = fake.received_targets_rad().iter().map(|t| t[j]).collect();
    for w in targets.windows(2) {
        assert!(w[1] >= w[0] - 1e-9 && w[1] - w[0] <= step + GRID_TOLERANCE_RAD, "a step of {} rad (at most {step})", w[1] - w[0]);
    }
    let sent_before_commands = targets.len() - recovering.len();
    let back = targets.iter().position(|&q| b.limits()[j].contains(q)).expect("the joint reaches its range") - sent_before_commands;
    assert_eq!(back, 9, "0.19 rad at 0.02 rad per command: inside at the 10th command ({targets:?})");
    assert!(recovering[..9].iter().all(|&r| r) && recovering[9..].iter().all(|&r| !r), "{recovering:?}");
}

/// The velocity limit also applies from the measured position: a joint measured
/// far from its target (pushed, or blocked) is never commanded farther from where
/// it is; its target steps toward it, one velocity-limited step at a time.
#[test]
fn the_velocity_limit_also_applies_from_the_measured_position() {
    let (fake, mut b) = start();
    let cfg = *b.config();
    let max_step = cfg.max_velocity_rad_s * cfg.dt_s();
    let t0 = *b.last_target_rad();
    let j = (0..JOINT_COUNT).find(|&i| b.limits()[i].upper_rad - t0[i] > 0.6).expect("a joint with room above its target");
    // The joint reads 0.5 rad above its target (pushed), more than the allowed gap.
    fake.inject(Fault::PositionOffset { joint: j, offset_rad: 0.5 });
    let s = b.read_state().unwrap();
    assert_eq!(s.outside_limits_joints, 0, "still inside its limits: tracked, not frozen");
    let measured = s.positions_rad[j];
    assert!(measured - t0[j] > cfg.max_tracking_gap_rad);
    // A command that holds the joint where it is told to be, or pushes it further down.
    let mut q = t0;
    q[j] = b.limits()[j].lower_rad;
    let mut prev = t0[j];
    for _ in 0..5 {
        std::thread::sleep(Duration::from_millis(10));
        assert!(matches!(b.command(&q), SafetyOutcome::Applied { .. }));
        let now = b.last_target_rad()[j];
        assert!(now > prev, "the target moved away from the measured position: {prev} -> {now}");
        assert!(now - prev <= max_step + 1e-9, "a step of {} rad, more than the velocity limit", now - prev);
        prev = now;
    }
    // Without the offset the measurement agrees with the target: the command is followed again.
    fake.clear_faults();
    b.read_state().unwrap();
    std::thread::sleep(Duration::from_millis(10));
    b.command(&q);
    assert!(b.last_target_rad()[j] < prev, "the command is followed once the joint is where it is told");
}

#[test]
fn bad_input_holds_the_last_safe_position() {
    let (fake, mut b) = start();
    let held = *b.last_target_rad();
    let mut nan = held;
    nan[9] = f64::NAN;
    let mut inf = held;
    inf[0] = f64::NEG_INFINITY;
    for (input, want) in [
        (nan.to_vec(), HoldReason::NonFinite { joint: 9 }),
        (inf.to_vec(), HoldReason::NonFinite { joint: 0 }),
        (vec![0.1; 7], HoldReason::WrongLength { expected: JOINT_COUNT, got: 7 }),
        (vec![], HoldReason::WrongLength { expected: JOINT_COUNT, got: 0 }),
    ] {
        assert_eq!(b.command(&input), SafetyOutcome::Held(want));
        assert_eq!(*fake.received_targets_rad().last().unwrap(), held);
    }
    assert_eq!(b.hold(), SafetyOutcome::Held(HoldReason::Requested));
}

#[test]
fn watchdog_holds_when_the_loop_misses_its_deadline() {
    let mut cfg = fast_config();
    cfg.watchdog_timeout = Some(Duration::from_millis(20));
    let (fake, mut b) = start_with(FakeConfig::default(), cfg);
    let held = *b.last_target_rad();
    // (fast_config's disable delay is long: this test is about the late command, not the thread.)
    std::thread::sleep(Duration::from_millis(40));
    let out = b.command(&[1.0; JOINT_COUNT]);
    assert!(matches!(out, SafetyOutcome::Held(HoldReason::MissedDeadline { late_by_us }) if late_by_us > 0), "{out:?}");
    assert_eq!(*fake.received_targets_rad().last().unwrap(), held);
    // Back on time: commands apply again (velocity-limited from the held position).
    assert!(matches!(b.command(&[1.0; JOINT_COUNT]), SafetyOutcome::Applied { .. }));
}

/// The watchdog thread acts on its own when the runtime stops calling: after the
/// deadline it re-sends the hold, after `watchdog_disable_after` more it disables
/// every joint, and the backend refuses commands from then on.
#[test]
fn the_watchdog_thread_holds_then_disables_the_hand_when_commands_stop() {
    let mut cfg = fast_config();
    cfg.watchdog_timeout = Some(Duration::from_millis(50));
    cfg.watchdog_disable_after = Duration::from_millis(50);
    let (fake, mut b) = start_with(FakeConfig::default(), cfg);
    for _ in 0..5 {
        let q = *b.last_target_rad();
        assert!(matches!(b.command(&q), SafetyOutcome::Applied { .. }));
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(fake.enabled_joints().iter().all(|&e| e), "enabled while commanded");
    let last = b.last_command_at();
    let sent = fake.received_targets_rad().len();
    // The runtime goes silent; nobody calls the backend. Watch the device.
    let disabled_at = loop {
        if fake.enabled_joints().iter().all(|&e| !e) {
            break Instant::now();
        }
        assert!(last.elapsed() < Duration::from_secs(5), "the watchdog never disabled the joints");
        std::thread::sleep(Duration::from_micros(500));
    };
    let deadline = last + cfg.watchdog();
    assert!(
        disabled_at >= deadline + cfg.watchdog_disable_after,
        "disabled {:?} after the last command, before the deadline plus the delay",
        disabled_at - last
    );
    assert!(fake.received_targets_rad().len() > sent, "the watchdog re-sent the hold before disabling");
    println!(
        "watchdog: joints disabled {:.1} ms after the deadline (hold at the deadline, disable {} ms later)",
        1e3 * (disabled_at - deadline).as_secs_f64(),
        cfg.watchdog_disable_after.as_millis()
    );
    assert!(matches!(b.stopped(), Some(StopReason::Watchdog { silent_ms }) if silent_ms >= 100), "{:?}", b.stopped());
    let q = *b.last_target_rad();
    assert!(matches!(b.command(&q), SafetyOutcome::Stopped(StopReason::Watchdog { .. })));
    let measured = 1e3 * (b.watchdog_disabled_at().expect("recorded") - deadline).as_secs_f64();
    assert!(measured >= 50.0, "{measured} ms");
}

#[test]
fn stop_and_drop_disable_the_hand() {
    let (fake, mut b) = start();
    b.stop().unwrap();
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
    assert_eq!(all_joint_values(&fake, joint::CONTROL_MODE), vec![od::CONTROL_MODE_DEFAULT as u64; JOINT_COUNT]);
    assert_eq!(fake.object(hand::PDO_ENABLED.id).unwrap().raw, 0);
    assert_eq!(b.command(&[0.0; JOINT_COUNT]), SafetyOutcome::Stopped(StopReason::Stopped));

    let (fake, b) = start();
    assert_eq!(fake.enabled_joints(), [true; JOINT_COUNT]);
    drop(b);
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
}

#[test]
fn joints_follow_targets_and_feedback_streams() {
    let mut cfg = fast_config();
    cfg.max_velocity_rad_s = 50.0;
    let mut fc = FakeConfig::default();
    for (i, (_, lo, hi)) in kite_wuji::safety::WUJI_RIGHT_URDF_LIMITS_RAD.iter().enumerate() {
        fc.initial_positions_rad[i] = 0.5 * (lo + hi);
    }
    let (fake, mut b) = start_with(fc, cfg);
    let before = b.hand().link_stats().pdo_frames_received;
    let s0 = b.read_state().unwrap();
    let r = b.home(Duration::from_secs(3)).unwrap();
    assert!(r.reached, "{r:?}");
    let s1 = b.read_state().unwrap();
    let home = b.home_pose_rad();
    let err0: f64 = s0.positions_rad.iter().zip(&home).map(|(a, b)| (a - b).abs()).sum();
    let err1: f64 = s1.positions_rad.iter().zip(&home).map(|(a, b)| (a - b).abs()).sum();
    assert!(err1 < err0 * 0.5, "moved toward home: {err0} -> {err1}");
    assert!(s1.efforts.is_some() && s1.error_codes == Some([0; JOINT_COUNT]));
    assert!(b.hand().link_stats().pdo_frames_received > before);
    let truth = fake.positions_rad();
    for (m, t) in s1.positions_rad.iter().zip(truth) {
        assert!((m - t).abs() < 0.05);
    }
}

#[test]
fn status_reports_firmware_voltage_and_temperatures() {
    let (_fake, mut b) = start();
    let s = b.status().unwrap();
    assert_eq!(s.input_voltage_v, Some(24.0));
    assert_eq!(s.hand_temperature_c, Some(35.0));
    assert_eq!(s.joint_temperatures_c, Some([35.0; JOINT_COUNT]));
    assert!(s.joint_errors.is_empty());
    assert_eq!(s.effort_limit_a, 1.5);
    assert_eq!(s.info.joint_firmware[0].to_string(), "6.4.0-J");
}

#[test]
fn failed_enable_leaves_the_hand_disabled() {
    let fake = FakeHand::new(FakeConfig::default());
    // Joint 12's control word ignores writes: the enable is never confirmed.
    fake.inject(Fault::IgnoreWrites { object: joint::CONTROL_WORD.at(JointId { finger: 3, joint: 0 }) });
    let e = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), fast_config()).err().unwrap();
    assert!(matches!(e, BackendError::Hand(HandError::Sdo(SdoError::Timeout { .. } | SdoError::ConfirmMismatch { .. }))), "{e}");
    assert_eq!(fake.enabled_joints(), [false; JOINT_COUNT]);
}
