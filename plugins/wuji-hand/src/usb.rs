//! Real USB transport through `nusb` (pure Rust). Not exercised by the tests
//! (no hardware here); kept small on purpose.
//!
//! The hand enumerates as a USB-CDC device; the protocol runs on interface 1
//! (bulk OUT 0x01, bulk IN 0x81). The kernel CDC-ACM driver is detached while
//! the transport is open and re-attached on drop.

use std::collections::VecDeque;
use std::time::Duration;

use nusb::transfer::{Buffer, Bulk, In, Out, TransferError};
use nusb::{Endpoint, MaybeFuture};

use crate::codec::MAX_FRAME_LEN;
use crate::transport::{Transport, TransportError};

/// STMicroelectronics vendor id used by the hand.
pub const WUJI_USB_VID: u16 = 0x0483;
/// Product id of the production hand firmware.
pub const WUJI_USB_PID: u16 = 0x2000;
/// Interface carrying the protocol.
pub const WUJI_USB_INTERFACE: u8 = 1;
/// Bulk OUT endpoint.
pub const WUJI_EP_OUT: u8 = 0x01;
/// Bulk IN endpoint.
pub const WUJI_EP_IN: u8 = 0x81;
/// IN transfers kept queued.
pub const RX_TRANSFERS_QUEUED: usize = 4;
/// Timeout of one OUT transfer.
pub const TX_TIMEOUT: Duration = Duration::from_millis(100);

/// Which device to open.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UsbFilter {
    pub vid: u16,
    pub pid: u16,
    /// iSerialNumber to select one hand; `None` accepts exactly one match.
    pub serial: Option<String>,
}

impl Default for UsbFilter {
    fn default() -> Self {
        UsbFilter { vid: WUJI_USB_VID, pid: WUJI_USB_PID, serial: None }
    }
}

/// Serial numbers of all attached hands matching `vid`/`pid` (devices without
/// an iSerialNumber are skipped, as in the vendor SDK).
pub fn list_serials(vid: u16, pid: u16) -> Result<Vec<String>, TransportError> {
    let devices = nusb::list_devices().wait().map_err(|e| TransportError::Usb(format!("enumerate: {e}")))?;
    Ok(devices.filter(|d| d.vendor_id() == vid && d.product_id() == pid).filter_map(|d| d.serial_number().map(str::to_owned)).collect())
}

/// The hand over USB bulk endpoints.
pub struct UsbTransport {
    device: nusb::Device,
    out_ep: Endpoint<Bulk, Out>,
    in_ep: Endpoint<Bulk, In>,
    pending_rx: VecDeque<Vec<u8>>,
    connected: bool,
    serial: String,
}

fn usb_err(what: &str, e: impl std::fmt::Display) -> TransportError {
    TransportError::Usb(format!("{what}: {e}"))
}

impl UsbTransport {
    /// Open the single hand matching `filter`: refuses 0 or more than 1 match,
    /// detaches the kernel driver, claims interface 1 and queues IN transfers.
    pub fn open(filter: &UsbFilter) -> Result<Self, TransportError> {
        let devices = nusb::list_devices().wait().map_err(|e| usb_err("enumerate", e))?;
        let matches: Vec<_> = devices
            .filter(|d| d.vendor_id() == filter.vid && d.product_id() == filter.pid)
            .filter(|d| match (d.serial_number(), &filter.serial) {
                (None, _) => false,
                (Some(_), None) => true,
                (Some(s), Some(want)) => s == want,
            })
            .collect();
        if matches.is_empty() {
            return Err(TransportError::NoDevice { vid: filter.vid, pid: filter.pid, serial: filter.serial.clone() });
        }
        if matches.len() > 1 {
            return Err(TransportError::MultipleDevices {
                vid: filter.vid,
                pid: filter.pid,
                count: matches.len(),
                serials: matches.iter().filter_map(|d| d.serial_number().map(str::to_owned)).collect(),
            });
        }
        let info = &matches[0];
        let serial = info.serial_number().unwrap_or_default().to_owned();
        let device = info.open().wait().map_err(|e| usb_err("open", e))?;
        let interface = device.detach_and_claim_interface(WUJI_USB_INTERFACE).wait().map_err(|e| usb_err("claim interface 1", e))?;
        let out_ep = interface.endpoint::<Bulk, Out>(WUJI_EP_OUT).map_err(|e| usb_err("bulk OUT 0x01", e))?;
        let mut in_ep = interface.endpoint::<Bulk, In>(WUJI_EP_IN).map_err(|e| usb_err("bulk IN 0x81", e))?;
        for _ in 0..RX_TRANSFERS_QUEUED {
            let buf = in_ep.allocate(MAX_FRAME_LEN);
            in_ep.submit(buf);
        }
        Ok(UsbTransport { device, out_ep, in_ep, pending_rx: VecDeque::new(), connected: true, serial })
    }

    /// iSerialNumber of the opened hand.
    pub fn serial(&self) -> &str {
        &self.serial
    }

    fn map_transfer_error(&mut self, e: TransferError) -> TransportError {
        if e == TransferError::Disconnected {
            self.connected = false;
            TransportError::Disconnected
        } else {
            usb_err("transfer", e)
        }
    }
}

impl Transport for UsbTransport {
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        if !self.connected {
            return Err(TransportError::Disconnected);
        }
        if frame.len() > MAX_FRAME_LEN {
            return Err(TransportError::FrameTooLong { len: frame.len(), max: MAX_FRAME_LEN });
        }
        let c = self.out_ep.transfer_blocking(Buffer::from(frame.to_vec()), TX_TIMEOUT);
        c.status.map_err(|e| self.map_transfer_error(e))
    }

    fn recv(&mut self, timeout: std::time::Duration) -> Result<Option<Vec<u8>>, TransportError> {
        if let Some(f) = self.pending_rx.pop_front() {
            return Ok(Some(f));
        }
        if !self.connected {
            return Err(TransportError::Disconnected);
        }
        let Some(c) = self.in_ep.wait_next_complete(timeout) else { return Ok(None) };
        let data = c.buffer[..c.actual_len.min(c.buffer.len())].to_vec();
        let status = c.status;
        // Keep RX_TRANSFERS_QUEUED transfers in flight.
        let mut buf = c.buffer;
        buf.clear();
        buf.set_requested_len(MAX_FRAME_LEN);
        self.in_ep.submit(buf);
        status.map_err(|e| self.map_transfer_error(e))?;
        Ok((!data.is_empty()).then_some(data))
    }

    fn is_connected(&self) -> bool {
        self.connected
    }
}

impl Drop for UsbTransport {
    fn drop(&mut self) {
        self.in_ep.cancel_all();
        // Best effort: give the CDC-ACM driver its interface back.
        let _ = self.device.attach_kernel_driver(WUJI_USB_INTERFACE);
    }
}
