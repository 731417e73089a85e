//! The byte-frame transport between the host and the hand.

use std::time::Duration;

use thiserror::Error;

/// Errors of a transport.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum TransportError {
    /// The device went away (unplugged, powered off, or the fake's injected disconnect).
    #[error("device disconnected")]
    Disconnected,
    /// No device matched the USB filter.
    #[error("no Wuji hand found (VID 0x{vid:04X}, PID 0x{pid:04X}{}); check the cable, power and udev rule", serial_hint(.serial))]
    NoDevice { vid: u16, pid: u16, serial: Option<String> },
    /// More than one device matched; pass a serial number.
    #[error("{count} Wuji hands match VID 0x{vid:04X} PID 0x{pid:04X} (serials {serials:?}); select one by serial number")]
    MultipleDevices { vid: u16, pid: u16, count: usize, serials: Vec<String> },
    /// A USB-level failure (open, claim, transfer).
    #[error("USB error: {0}")]
    Usb(String),
    /// The frame is larger than one USB transfer may carry.
    #[error("frame of {len} bytes exceeds the {max}-byte transfer limit")]
    FrameTooLong { len: usize, max: usize },
}

fn serial_hint(serial: &Option<String>) -> String {
    serial.as_ref().map(|s| format!(", serial {s:?}")).unwrap_or_default()
}

/// A link that carries whole frames to and from the hand.
///
/// Implementations: [`crate::usb::UsbTransport`] (real hardware, feature `usb`)
/// and [`crate::fake::FakeTransport`] (in-process simulated device).
pub trait Transport: Send {
    /// Send one frame (at most [`crate::codec::MAX_FRAME_LEN`] bytes).
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError>;
    /// Wait up to `timeout` for one received frame. `Ok(None)` on timeout.
    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, TransportError>;
    /// `false` once the transport has seen the device go away.
    fn is_connected(&self) -> bool;
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        (**self).send(frame)
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, TransportError> {
        (**self).recv(timeout)
    }
    fn is_connected(&self) -> bool {
        (**self).is_connected()
    }
}
