//! KITE backend for the physical Wuji hand.
//!
//! Layers, bottom up:
//! * [`transport`]: the [`Transport`](transport::Transport) trait; [`usb`] (real
//!   hardware via `nusb`, feature `usb`) and [`fake`] (in-process simulated hand);
//! * [`codec`]: frames, SDO and PDO messages, position encoding;
//! * [`od`]: the object dictionary, firmware versions and feature flags;
//! * [`sdo`]: batched SDO requests, confirmed writes, timeouts;
//! * [`hand`]: the driver (init sequence, limits, enable, PDO realtime);
//! * [`safety`]: limits, velocity limit, error bits (pure logic);
//! * [`backend`]: [`HandBackend`](backend::HandBackend), the runtime-facing API,
//!   and [`control_loop_timing`](backend::control_loop_timing).
//!
//! Entry points for the `kite hand` CLI: [`backend::HandBackend::start`],
//! [`backend::HandBackend::status`], [`backend::HandBackend::home`],
//! [`backend::HandBackend::limits`], [`backend::control_loop_timing`],
//! [`usb::UsbTransport::open`] and [`fake::FakeHand`].

pub mod backend;
pub mod codec;
pub mod fake;
pub mod hand;
pub mod od;
pub mod safety;
pub mod sdo;
pub mod transport;
#[cfg(feature = "usb")]
pub mod usb;

pub use backend::{control_loop_timing, BackendConfig, BackendError, HandBackend, HandState, HandStatus, TimingReport};
pub use fake::{FakeConfig, FakeHand, FakeTransport, Fault};
pub use safety::{BodyLimits, SafetyOutcome};
pub use transport::{Transport, TransportError};
