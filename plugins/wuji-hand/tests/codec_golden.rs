//! Golden-byte tests of the frame codec. Every expected frame is written out
//! by hand from the documented layout:
//!
//! ```text
//! AA 55 | src 00 | dst A0 | desc (BE) = (n_blocks-1)<<10 | 0xA0 | type (21 SDO / 11 PDO) | prefix 00
//! payload | 00 00 CRC slot | zero pad to a multiple of 16 bytes
//! ```
//!
//! so a 1-block frame has desc `00 A0`, 2 blocks `04 A0`, 6 blocks `14 A0`,
//! 16 blocks `3C A0`.

use kite_wuji::codec::*;
use kite_wuji::od::{hand, joint, JointId, ObjectId};

/// Header of a host SDO frame of `blocks` 16-byte blocks.
fn sdo_header(desc_hi: u8) -> Vec<u8> {
    vec![0xAA, 0x55, 0x00, 0xA0, desc_hi, 0xA0, 0x21, 0x00]
}

fn pad_to(mut v: Vec<u8>, len: usize) -> Vec<u8> {
    v.resize(len, 0);
    v
}

fn one_sdo(m: SdoMessage) -> Vec<u8> {
    let f = encode_sdo_frames(&[m]);
    assert_eq!(f.len(), 1);
    f.into_iter().next().unwrap()
}

#[test]
fn sdo_read_request() {
    // finger 1 joint 0 ActualPosition: 0x2000 + 1*0x800 + 0*0x100 + 0x64 = 0x2864, sub 0.
    let object = joint::ACTUAL_POSITION.at(JointId { finger: 1, joint: 0 });
    assert_eq!(object, ObjectId::new(0x2864, 0));
    // payload 30 28 64 00 (4 B) + CRC slot -> 14 B -> one block.
    let mut want = sdo_header(0x00);
    want.extend([0x30, 0x28, 0x64, 0x00]);
    let want = pad_to(want, 16);
    assert_eq!(one_sdo(SdoMessage::ReadRequest { object }), want);
    assert_eq!(decode_host_frame(&want).unwrap(), HostFrame::Sdo(vec![SdoMessage::ReadRequest { object }]));
}

#[test]
fn sdo_write_requests_each_size() {
    // u8: PdoEnabled 0x52A0.5 = 1 -> 20 52 A0 05 01
    let m8 = SdoMessage::WriteRequest { object: hand::PDO_ENABLED.id, value: SdoValue::u8(1) };
    let want8 = pad_to([sdo_header(0x00), vec![0x20, 0x52, 0xA0, 0x05, 0x01]].concat(), 16);
    assert_eq!(one_sdo(m8), want8);

    // u16: thumb joint0 control word 0x2040.0 = 1 (enable) -> 22 20 40 00 01 00
    let m16 = SdoMessage::WriteRequest { object: ObjectId::new(0x2040, 0), value: SdoValue::u16(1) };
    let want16 = pad_to([sdo_header(0x00), vec![0x22, 0x20, 0x40, 0x00, 0x01, 0x00]].concat(), 16);
    assert_eq!(one_sdo(m16), want16);

    // u32: PdoInterval 0x52A4.5 = 1000 us = 0x3E8 -> 24 52 A4 05 E8 03 00 00
    // 8 + 8 + 2 = 18 B -> two blocks -> desc 04 A0.
    let m32 = SdoMessage::WriteRequest { object: hand::PDO_INTERVAL_US.id, value: SdoValue::u32(1000) };
    let want32 = pad_to([sdo_header(0x04), vec![0x24, 0x52, 0xA4, 0x05, 0xE8, 0x03, 0x00, 0x00]].concat(), 32);
    assert_eq!(one_sdo(m32), want32);

    // u64: 0x1234.1 = 0x0102030405060708 -> 28 12 34 01 08 07 06 05 04 03 02 01
    let m64 = SdoMessage::WriteRequest { object: ObjectId::new(0x1234, 1), value: SdoValue::u64(0x0102_0304_0506_0708) };
    let want64 = pad_to([sdo_header(0x04), vec![0x28, 0x12, 0x34, 0x01, 0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01]].concat(), 32);
    assert_eq!(one_sdo(m64), want64);

    for (m, f) in [(m8, want8), (m16, want16), (m32, want32), (m64, want64)] {
        assert_eq!(decode_host_frame(&f).unwrap(), HostFrame::Sdo(vec![m]));
    }
}

/// Device frames carry their own src/dst; the host ignores them.
fn device_sdo(payload: &[u8], total: usize, desc_hi: u8) -> Vec<u8> {
    pad_to([vec![0xAA, 0x55, 0xA0, 0x00, desc_hi, 0xA0, 0x21, 0x00], payload.to_vec()].concat(), total)
}

#[test]
fn sdo_responses_all_kinds() {
    let pos = ObjectId::new(0x2864, 0);
    let cases: Vec<(Vec<u8>, SdoMessage)> = vec![
        // read OK u8: Handedness 0x5090.0 = 1 (left)
        (vec![0x35, 0x50, 0x90, 0x00, 0x01], SdoMessage::ReadOk { object: hand::HANDEDNESS.id, value: SdoValue::u8(1) }),
        // read OK u16: EffortLimit thumb j0 0x2007.2 = 1500 mA = 0x05DC
        (vec![0x37, 0x20, 0x07, 0x02, 0xDC, 0x05], SdoMessage::ReadOk { object: ObjectId::new(0x2007, 2), value: SdoValue::u16(1500) }),
        // read OK u32: 0x2864.0 = 0x12345678
        (vec![0x39, 0x28, 0x64, 0x00, 0x78, 0x56, 0x34, 0x12], SdoMessage::ReadOk { object: pos, value: SdoValue::u32(0x1234_5678) }),
        // read OK u64
        (
            vec![0x3D, 0x12, 0x34, 0x01, 0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01],
            SdoMessage::ReadOk { object: ObjectId::new(0x1234, 1), value: SdoValue::u64(0x0102_0304_0506_0708) },
        ),
        // read error: InputVoltage 0x520A.10, code 0x06020000 LE = 00 00 02 06
        (vec![0x33, 0x52, 0x0A, 0x0A, 0x00, 0x00, 0x02, 0x06], SdoMessage::ReadError { object: hand::INPUT_VOLTAGE_V.id, code: 0x0602_0000 }),
        // write OK: 0x2040.0
        (vec![0x21, 0x20, 0x40, 0x00], SdoMessage::WriteOk { object: ObjectId::new(0x2040, 0) }),
        // write error: 0x2040.0, code 0x06090030 LE = 30 00 09 06
        (vec![0x23, 0x20, 0x40, 0x00, 0x30, 0x00, 0x09, 0x06], SdoMessage::WriteError { object: ObjectId::new(0x2040, 0), code: 0x0609_0030 }),
    ];
    for (payload, msg) in &cases {
        let total = if payload.len() + 10 <= 16 { 16 } else { 32 };
        let frame = device_sdo(payload, total, if total == 16 { 0x00 } else { 0x04 });
        assert_eq!(decode_device_frame(&frame).unwrap(), DeviceFrame::Sdo(vec![*msg]), "{payload:02X?}");
        // The encoder (used by the fake device) produces the same sub-message bytes.
        let mut enc = Vec::new();
        msg.encode_into(&mut enc);
        assert_eq!(&enc, payload);
    }
    // Several answers in one frame, then the 00 terminator and padding.
    let payload: Vec<u8> = [vec![0x21, 0x20, 0x40, 0x00], vec![0x39, 0x28, 0x64, 0x00, 0x78, 0x56, 0x34, 0x12]].concat();
    let frame = device_sdo(&payload, 32, 0x04);
    assert_eq!(
        decode_device_frame(&frame).unwrap(),
        DeviceFrame::Sdo(
            vec![SdoMessage::WriteOk { object: ObjectId::new(0x2040, 0) }, SdoMessage::ReadOk { object: pos, value: SdoValue::u32(0x1234_5678) },]
        )
    );
}

#[test]
fn pdo_read_request() {
    // payload 00 02 -> one block, type 11.
    let want = pad_to(vec![0xAA, 0x55, 0x00, 0xA0, 0x00, 0xA0, 0x11, 0x00, 0x00, 0x02], 16);
    let pdo = HostPdo::ReadRequest { read_id: PdoReadId::PositionEffortError };
    assert_eq!(encode_host_pdo(&pdo), want);
    assert_eq!(decode_host_frame(&want).unwrap(), HostFrame::Pdo(pdo));
}

#[test]
fn pdo_command_with_sign_flip() {
    // 1.0 rad -> round(1.0 * 2147483647 / (2 pi)) = 341782638 = 0x145F306E.
    // Joint 4 (finger 1 joint 0) is reversed: -341782638 = 0xEBA0CF92 -> LE 92 CF A0 EB.
    // 0.5 rad on joint 0 (thumb, not reversed): 170891319 = 0x0A2F9837 -> LE 37 98 2F 0A.
    let mut q = [0.0f64; 20];
    q[0] = 0.5;
    q[4] = 1.0;
    let raw = targets_rad_to_raw(&q);
    assert_eq!(raw[0], 170_891_319);
    assert_eq!(raw[4], -341_782_638);
    let pdo = HostPdo::Command { read_id: PdoReadId::PositionEffortError, targets_raw: raw, timestamp_us: 0x0A0B_0C0D };
    // payload: 01 02 | 20 x i32 LE | u32 timestamp LE = 86 B; + 8 + 2 = 96 B = 6 blocks -> desc 14 A0.
    let mut want = vec![0xAA, 0x55, 0x00, 0xA0, 0x14, 0xA0, 0x11, 0x00, 0x01, 0x02];
    want.extend([0x37, 0x98, 0x2F, 0x0A]); // joint 0
    want.extend([0u8; 12]); // joints 1..3
    want.extend([0x92, 0xCF, 0xA0, 0xEB]); // joint 4
    want.extend([0u8; 15 * 4]); // joints 5..19
    want.extend([0x0D, 0x0C, 0x0B, 0x0A]); // timestamp
    let want = pad_to(want, 96);
    assert_eq!(encode_host_pdo(&pdo), want);
    assert_eq!(decode_host_frame(&want).unwrap(), HostFrame::Pdo(pdo));
}

#[test]
fn pdo_latency_test_request() {
    let want = pad_to(vec![0xAA, 0x55, 0x00, 0xA0, 0x00, 0xA0, 0x11, 0x00, 0xD0, 0xD0, 0x04, 0x03, 0x02, 0x01], 16);
    assert_eq!(encode_host_pdo(&HostPdo::LatencyTest { id: 0x0102_0304 }), want);
}

#[test]
fn tpdo_positions_feedback() {
    // payload: 00 01 | 20 x i32 LE (82 B) -> 92 B -> 96 B (6 blocks).
    let mut f = vec![0xAA, 0x55, 0xA0, 0x00, 0x14, 0xA0, 0x11, 0x00, 0x00, 0x01];
    for i in 0..20i32 {
        f.extend((i * 1000 - 7).to_le_bytes());
    }
    let f = pad_to(f, 96);
    let DeviceFrame::Pdo(DevicePdo::Positions(p)) = decode_device_frame(&f).unwrap() else { panic!("not TPDO 0x01") };
    for (i, v) in p.iter().enumerate() {
        assert_eq!(*v, i as i32 * 1000 - 7);
    }
    // 0x145F306E on reversed joint 4 reads back as -1.0 rad.
    let mut raw = [0i32; 20];
    raw[4] = 0x145F_306E;
    assert!((raw_to_targets_rad(&raw)[4] + 1.0).abs() < 1e-8);
}

#[test]
fn tpdo_position_effort_error_feedback() {
    // payload: 00 02 | 20 x {i32 pos, f32 effort, u32 error} (242 B) -> 252 B -> 256 B (16 blocks, desc 3C A0).
    let mut f = vec![0xAA, 0x55, 0xA0, 0x00, 0x3C, 0xA0, 0x11, 0x00, 0x00, 0x02];
    for i in 0..20u32 {
        f.extend((i as i32 - 10).to_le_bytes());
        f.extend([0x00, 0x00, 0xC0, 0x3F]); // 1.5f32
        f.extend((1u32 << i).to_le_bytes());
    }
    let f = pad_to(f, 256);
    let DeviceFrame::Pdo(DevicePdo::PositionEffortError(j)) = decode_device_frame(&f).unwrap() else { panic!() };
    for (i, r) in j.iter().enumerate() {
        assert_eq!(r.position_raw, i as i32 - 10);
        assert_eq!(r.effort, 1.5);
        assert_eq!(r.error_code, 1 << i);
    }
    // The fake device's encoder produces exactly these bytes.
    assert_eq!(&encode_device_pdo(&DevicePdo::PositionEffortError(j))[8..], &f[8..]);
}

#[test]
fn decoder_errors_are_typed() {
    assert_eq!(decode_device_frame(&[0xAA, 0x55, 0]), Err(CodecError::TooShort { len: 3 }));
    assert_eq!(decode_device_frame(&[0x55, 0xAA, 0, 0, 0, 0, 0x21, 0]), Err(CodecError::BadMagic { found: [0x55, 0xAA] }));
    assert_eq!(decode_device_frame(&pad_to(vec![0xAA, 0x55, 0, 0, 0, 0xA0, 0x42, 0], 16)), Err(CodecError::UnknownFrameType(0x42)));
    assert_eq!(
        decode_device_frame(&pad_to([sdo_header(0), vec![0x77, 0, 0, 0]].concat(), 16)),
        Err(CodecError::UnknownSdoControl { control: 0x77, offset: 0 })
    );
    // A u32 read answer cut after 2 value bytes.
    assert!(matches!(
        decode_device_frame(&[sdo_header(0), vec![0x39, 0x28, 0x64, 0x00, 0x01, 0x02]].concat()),
        Err(CodecError::Truncated { what: "SDO value", .. })
    ));
    // TPDO 0x02 too short.
    assert!(matches!(decode_device_frame(&pad_to(vec![0xAA, 0x55, 0, 0, 0, 0xA0, 0x11, 0, 0x00, 0x02], 32)), Err(CodecError::Truncated { .. })));
    assert_eq!(decode_device_frame(&pad_to(vec![0xAA, 0x55, 0, 0, 0, 0xA0, 0x11, 0, 0x00, 0x07], 16)), Err(CodecError::UnknownPdo { write_id: 0, read_id: 7 }));
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

        /// Arbitrary bytes never panic either decoder.
        #[test]
        fn decoders_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let _ = decode_device_frame(&bytes);
            let _ = decode_host_frame(&bytes);
            let _ = decode_header(&bytes);
        }

        /// Valid headers with arbitrary payloads (the interesting part of the input space).
        #[test]
        fn decoders_never_panic_on_valid_headers(ty in prop_oneof![Just(0x21u8), Just(0x11u8)], payload in proptest::collection::vec(any::<u8>(), 0..520)) {
            let mut f = vec![0xAA, 0x55, 0x00, 0xA0, 0x00, 0xA0, ty, 0x00];
            f.extend(payload);
            let _ = decode_device_frame(&f);
            let _ = decode_host_frame(&f);
        }

        /// Position encoding round-trips within one LSB inside +-pi.
        #[test]
        fn position_roundtrip(rad in -std::f64::consts::PI..std::f64::consts::PI, rev in any::<bool>()) {
            let back = raw_to_rad(rad_to_raw(rad, rev), rev);
            prop_assert!((back - rad).abs() < 1e-8);
        }

        /// Any PDO command survives encode -> decode.
        #[test]
        fn pdo_command_roundtrip(t in proptest::array::uniform20(any::<i32>()), ts in any::<u32>()) {
            let pdo = HostPdo::Command { read_id: PdoReadId::Positions, targets_raw: t, timestamp_us: ts };
            prop_assert_eq!(decode_host_frame(&encode_host_pdo(&pdo)).unwrap(), HostFrame::Pdo(pdo));
        }
    }
}
