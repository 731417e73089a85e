#![allow(dead_code)]
//! Shared helpers of the integration tests (short timeouts: the fake answers in microseconds).

use std::time::Duration;

use kite_wuji::backend::{BackendConfig, HandBackend};
use kite_wuji::fake::{FakeConfig, FakeHand, FakeTransport};
use kite_wuji::hand::HandConfig;
use kite_wuji::safety::wuji_right_urdf_limits;
use kite_wuji::sdo::SdoConfig;

pub const TEST_SDO_TIMEOUT: Duration = Duration::from_millis(40);

pub fn fast_config() -> BackendConfig {
    BackendConfig {
        hand: HandConfig { sdo: SdoConfig { timeout: TEST_SDO_TIMEOUT, retry_interval: Duration::from_millis(2) }, ..HandConfig::default() },
        rate_hz: 100.0,
        max_velocity_rad_s: 2.0,
        // Generous: tests must not trip the watchdog on a loaded machine unless they mean to.
        watchdog_timeout: Some(Duration::from_secs(5)),
        watchdog_disable_after: Duration::from_secs(5),
        probe_interval: Duration::from_millis(5),
        feedback_timeout: Duration::from_millis(20),
        // Generous too: a loaded machine may not poll the link for a while.
        silent_link_timeout: Duration::from_secs(5),
        max_tracking_gap_rad: kite_wuji::backend::DEFAULT_MAX_TRACKING_GAP_RAD,
    }
}

pub fn start_with(fake_cfg: FakeConfig, cfg: BackendConfig) -> (FakeHand, HandBackend<FakeTransport>) {
    let fake = FakeHand::new(fake_cfg);
    let backend = HandBackend::start(fake.transport(), &wuji_right_urdf_limits(), cfg).expect("backend starts on the fake");
    (fake, backend)
}

pub fn start() -> (FakeHand, HandBackend<FakeTransport>) {
    start_with(FakeConfig::default(), fast_config())
}
