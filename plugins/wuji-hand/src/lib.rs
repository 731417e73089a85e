//! KITE backend for the physical Wuji hand.
pub mod codec;
pub mod od;
pub mod transport;
#[cfg(feature = "usb")]
pub mod usb;
pub mod sdo;
pub mod safety;
pub mod hand;
