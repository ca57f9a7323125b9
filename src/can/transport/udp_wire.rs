//! python-can's `udp_multicast` datagram: one msgpack map per frame.
//!
//! python-can (can/interfaces/udp_multicast/utils.py, `pack_message`) writes
//! `msgpack.packb(dict, use_bin_type=True)` of a dict with, in this order: timestamp (float),
//! arbitration_id (int), is_extended_id, is_remote_frame, is_error_frame (bools), channel (None or
//! str), dlc (int: the number of data bytes, up to 64 for CAN FD), data (bin), is_fd,
//! bitrate_switch, error_state_indicator (bools). The receiver rebuilds
//! `can.Message(check=True, **dict)`, so unknown keys, a DLC that does not match the data, an ID
//! too large for its kind, or a bit-rate switch / error state indicator on a classic frame are
//! errors there; they are "malformed" here. Keys may come in any order; missing keys take
//! `can.Message`'s defaults (note: `is_extended_id` defaults to true).
//!
//! Beyond python-can's own check, a CAN FD frame must have a length a DLC code gives (0-8, 12,
//! 16, 20, 24, 32, 48, 64): python-can accepts 9 bytes, no CAN FD bus carries them, and
//! [`Frame`] cannot hold them; such a datagram is malformed too. The error state indicator is
//! read and checked but not kept ([`Frame`] has no field for it, and the plant has no use for the
//! sender's error state); we always send it as false.

use std::time::{SystemTime, UNIX_EPOCH};

use rmp::Marker;
use rmp::decode::{self, Bytes};
use rmp::encode;

use super::BusError;
use crate::can::frame::{CLASSIC_MAX_LEN, FD_MAX_LEN, MAX_EXTENDED_ID, MAX_STANDARD_ID};
use crate::can::{CanId, Frame};

/// Largest datagram we write: the 11 keys with a 29-bit ID and 64 data bytes take 220 bytes.
pub(super) const MAX_DATAGRAM_OUT: usize = 256;

/// What one datagram held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Decoded {
    /// A data frame: classic or CAN FD, standard or extended ID.
    Data(Frame),
    /// An error frame (`is_error_frame`), with python-can's error class bits in its ID.
    Error(BusError),
    /// A valid remote frame, which the plant does not take.
    Remote,
}

/// Why a datagram is not a python-can message. No allocation: reasons are static.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Malformed(pub &'static str);

/// Writes `frame` as python-can writes a `can.Message` into `buf`; returns the length.
pub(super) fn encode(
    frame: &Frame,
    timestamp: SystemTime,
    buf: &mut [u8; MAX_DATAGRAM_OUT],
) -> usize {
    let ts = timestamp
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let mut w: &mut [u8] = &mut buf[..];
    // Writing into a fixed slice fails only when it is too small; the largest frame takes 220
    // of the 256 bytes, and the unit test below pins the size, so the results are safe to ignore.
    let _ = write_all(&mut w, frame, ts);
    MAX_DATAGRAM_OUT - w.len()
}

fn write_all(w: &mut &mut [u8], frame: &Frame, ts: f64) -> Option<()> {
    encode::write_map_len(w, 11).ok()?;
    encode::write_str(w, "timestamp").ok()?;
    encode::write_f64(w, ts).ok()?;
    encode::write_str(w, "arbitration_id").ok()?;
    encode::write_uint(w, u64::from(frame.id())).ok()?;
    for (key, value) in [
        ("is_extended_id", frame.is_extended()),
        ("is_remote_frame", false),
        ("is_error_frame", false),
    ] {
        encode::write_str(w, key).ok()?;
        encode::write_bool(w, value).ok()?;
    }
    encode::write_str(w, "channel").ok()?;
    encode::write_nil(w).ok()?;
    encode::write_str(w, "dlc").ok()?;
    encode::write_uint(w, frame.len() as u64).ok()?;
    encode::write_str(w, "data").ok()?;
    encode::write_bin(w, frame.data()).ok()?;
    for (key, value) in [
        ("is_fd", frame.is_fd()),
        ("bitrate_switch", frame.bitrate_switch()),
        ("error_state_indicator", false),
    ] {
        encode::write_str(w, key).ok()?;
        encode::write_bool(w, value).ok()?;
    }
    Some(())
}

/// Reads one datagram.
pub(super) fn decode(datagram: &[u8]) -> Result<Decoded, Malformed> {
    let mut rd = Bytes::new(datagram);
    let n = decode::read_map_len(&mut rd).map_err(|_| Malformed("not a msgpack map"))?;
    let mut id: u64 = 0;
    let mut extended = true;
    let mut remote = false;
    let mut error = false;
    let mut fd = false;
    let mut brs = false;
    let mut esi = false;
    let mut dlc: Option<u64> = None;
    let mut data: &[u8] = &[];
    for _ in 0..n {
        let key = read_str(&mut rd)?;
        match key {
            "arbitration_id" => id = read_uint(&mut rd)?,
            "is_extended_id" => extended = read_bool(&mut rd)?,
            "is_remote_frame" => remote = read_bool(&mut rd)?,
            "is_error_frame" => error = read_bool(&mut rd)?,
            "is_fd" => fd = read_bool(&mut rd)?,
            "bitrate_switch" => brs = read_bool(&mut rd)?,
            "error_state_indicator" => esi = read_bool(&mut rd)?,
            // A `can.Message` argument python-can does not send, but would accept.
            "is_rx" => {
                read_bool(&mut rd)?;
            }
            "dlc" => dlc = Some(read_uint(&mut rd)?),
            "data" => data = read_bin(&mut rd)?,
            // Both are replaced or unused on receipt (python-can puts the receive time in).
            "timestamp" | "channel" => skip_scalar(&mut rd)?,
            _ => return Err(Malformed("unknown key (can.Message would reject it)")),
        }
    }
    if !rd.remaining_slice().is_empty() {
        return Err(Malformed("trailing bytes after the map"));
    }
    if remote && (error || fd) {
        return Err(Malformed(
            "a remote frame cannot be an error or CAN FD frame",
        ));
    }
    let max_id = if extended {
        MAX_EXTENDED_ID
    } else {
        u32::from(MAX_STANDARD_ID)
    };
    if id > u64::from(max_id) {
        return Err(Malformed("arbitration_id out of range"));
    }
    let max_len = if fd { FD_MAX_LEN } else { CLASSIC_MAX_LEN } as u64;
    if data.len() as u64 > max_len || dlc.is_some_and(|d| d > max_len) {
        return Err(Malformed("more data bytes than the frame type carries"));
    }
    // can.Message drops the data of a remote frame, so only its dlc counts.
    if !remote && dlc.is_some_and(|d| d != data.len() as u64) {
        return Err(Malformed("dlc does not match the data length"));
    }
    if !fd && (brs || esi) {
        return Err(Malformed(
            "bitrate_switch or error_state_indicator on a classic frame",
        ));
    }
    if error {
        let mut bytes = [0u8; 8];
        let n = data.len().min(8);
        bytes[..n].copy_from_slice(&data[..n]);
        return Ok(Decoded::Error(BusError {
            class: id as u32,
            data: bytes,
        }));
    }
    if remote {
        return Ok(Decoded::Remote);
    }
    let can_id = if extended {
        CanId::extended(id as u32)
    } else {
        CanId::standard(id as u16)
    }
    .ok_or(Malformed("arbitration_id out of range"))?;
    let frame = if fd {
        Frame::fd(can_id, data, brs)
    } else {
        Frame::classic(can_id, data)
    };
    frame
        .map(Decoded::Data)
        .map_err(|_| Malformed("CAN FD data length that no DLC code gives (9-11, 13-15, ...)"))
}

fn peek(rd: &Bytes<'_>) -> Result<Marker, Malformed> {
    rd.remaining_slice()
        .first()
        .map(|b| Marker::from_u8(*b))
        .ok_or(Malformed("truncated"))
}

fn take<'a>(rd: &mut Bytes<'a>, n: usize) -> Result<&'a [u8], Malformed> {
    let rest = rd.remaining_slice();
    if rest.len() < n {
        return Err(Malformed("truncated"));
    }
    let (head, tail) = rest.split_at(n);
    *rd = Bytes::new(tail);
    Ok(head)
}

fn read_str<'a>(rd: &mut Bytes<'a>) -> Result<&'a str, Malformed> {
    let len = decode::read_str_len(rd).map_err(|_| Malformed("map key is not a string"))?;
    std::str::from_utf8(take(rd, len as usize)?).map_err(|_| Malformed("key is not UTF-8"))
}

fn read_bool(rd: &mut Bytes<'_>) -> Result<bool, Malformed> {
    decode::read_bool(rd).map_err(|_| Malformed("expected a bool"))
}

fn read_uint(rd: &mut Bytes<'_>) -> Result<u64, Malformed> {
    decode::read_int(rd).map_err(|_| Malformed("expected a non-negative integer"))
}

fn read_bin<'a>(rd: &mut Bytes<'a>) -> Result<&'a [u8], Malformed> {
    let len = decode::read_bin_len(rd).map_err(|_| Malformed("data is not bin"))?;
    take(rd, len as usize)
}

fn skip_scalar(rd: &mut Bytes<'_>) -> Result<(), Malformed> {
    let payload = match peek(rd)? {
        Marker::Null | Marker::True | Marker::False | Marker::FixPos(_) | Marker::FixNeg(_) => 0,
        Marker::U8 | Marker::I8 => 1,
        Marker::U16 | Marker::I16 => 2,
        Marker::U32 | Marker::I32 | Marker::F32 => 4,
        Marker::U64 | Marker::I64 | Marker::F64 => 8,
        Marker::FixStr(_) | Marker::Str8 | Marker::Str16 | Marker::Str32 => {
            read_str(rd)?;
            return Ok(());
        }
        _ => return Err(Malformed("expected a scalar")),
    };
    take(rd, 1 + payload).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::time::Duration;

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    }

    /// What python-can 4.6.1 `pack_message` wrote for
    /// `Message(arbitration_id=0x123, data=[1, 2, 3], is_extended_id=False, timestamp=1.5)`.
    const PYTHON_CAN_0X123: &str = "8ba974696d657374616d70cb3ff8000000000000ae6172626974726174696f6e5f6964cd0123ae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6303a464617461c403010203a569735f6664c2ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";

    #[test]
    fn encodes_byte_for_byte_like_python_can() {
        let f = Frame::new(0x123, &[1, 2, 3]).unwrap();
        let mut buf = [0u8; MAX_DATAGRAM_OUT];
        let n = encode(&f, UNIX_EPOCH + Duration::from_millis(1500), &mut buf);
        assert_eq!(buf[..n], hex(PYTHON_CAN_0X123)[..]);
    }

    #[test]
    fn decodes_python_can_output() {
        let d = decode(&hex(PYTHON_CAN_0X123)).unwrap();
        assert_eq!(d, Decoded::Data(Frame::new(0x123, &[1, 2, 3]).unwrap()));
    }

    /// What python-can 4.6.1 `pack_message` wrote for `Message(arbitration_id=0x18DAF110,
    /// is_extended_id=True, is_fd=True, bitrate_switch=True, data=bytes(range(64)),
    /// timestamp=1.5)`.
    const PYTHON_CAN_FD64_EXT: &str = "8ba974696d657374616d70cb3ff8000000000000ae6172626974726174696f6e5f6964ce18daf110ae69735f657874656e6465645f6964c3af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6340a464617461c440000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f202122232425262728292a2b2c2d2e2f303132333435363738393a3b3c3d3e3fa569735f6664c3ae626974726174655f737769746368c3b56572726f725f73746174655f696e64696361746f72c2";

    /// `Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=bytes([0xAA, 0xBB]),
    /// timestamp=2.25)`: a classic frame with an extended ID.
    const PYTHON_CAN_EXT: &str = "8ba974696d657374616d70cb4002000000000000ae6172626974726174696f6e5f6964ce1fffffffae69735f657874656e6465645f6964c3af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c6302a464617461c402aabba569735f6664c2ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";

    /// `Message(arbitration_id=0x7FF, is_extended_id=False, is_fd=True, data=bytes([0x11]*12),
    /// timestamp=0.0)`: CAN FD without bit-rate switch, standard ID.
    const PYTHON_CAN_FD12: &str = "8ba974696d657374616d70cb0000000000000000ae6172626974726174696f6e5f6964cd07ffae69735f657874656e6465645f6964c2af69735f72656d6f74655f6672616d65c2ae69735f6572726f725f6672616d65c2a76368616e6e656cc0a3646c630ca464617461c40c111111111111111111111111a569735f6664c3ae626974726174655f737769746368c2b56572726f725f73746174655f696e64696361746f72c2";

    fn ext(raw: u32) -> CanId {
        CanId::extended(raw).unwrap()
    }

    #[test]
    fn extended_and_fd_frames_match_python_can_byte_for_byte() {
        let fd64: Vec<u8> = (0..64).collect();
        let cases = [
            (
                PYTHON_CAN_FD64_EXT,
                Frame::fd(ext(0x18DA_F110), &fd64, true).unwrap(),
                1500,
            ),
            (
                PYTHON_CAN_EXT,
                Frame::classic(ext(0x1FFF_FFFF), &[0xAA, 0xBB]).unwrap(),
                2250,
            ),
            (
                PYTHON_CAN_FD12,
                Frame::fd(CanId::standard(0x7FF).unwrap(), &[0x11; 12], false).unwrap(),
                0,
            ),
        ];
        for (reference, frame, ms) in cases {
            let mut buf = [0u8; MAX_DATAGRAM_OUT];
            let n = encode(&frame, UNIX_EPOCH + Duration::from_millis(ms), &mut buf);
            assert_eq!(buf[..n], hex(reference)[..], "{frame}");
            assert_eq!(decode(&hex(reference)), Ok(Decoded::Data(frame)), "{frame}");
        }
    }

    #[test]
    fn largest_frame_fits_the_buffer() {
        let f = Frame::fd(ext(0x1FFF_FFFF), &[0xFF; 64], true).unwrap();
        let mut buf = [0u8; MAX_DATAGRAM_OUT];
        let n = encode(&f, SystemTime::now(), &mut buf);
        assert_eq!(
            n, 220,
            "python-can's pack_message gives 220 bytes for this frame too"
        );
        assert_eq!(decode(&buf[..n]).unwrap(), Decoded::Data(f));
    }

    /// A map built by hand, so each test names the keys it changes.
    fn map(entries: &[(&str, Val)]) -> Vec<u8> {
        let mut v = Vec::new();
        encode::write_map_len(&mut v, entries.len() as u32).unwrap();
        for (k, val) in entries {
            encode::write_str(&mut v, k).unwrap();
            match val {
                Val::U(u) => {
                    encode::write_uint(&mut v, *u).unwrap();
                }
                Val::B(b) => encode::write_bool(&mut v, *b).unwrap(),
                Val::Bin(d) => encode::write_bin(&mut v, d).unwrap(),
                Val::S(s) => encode::write_str(&mut v, s).unwrap(),
                Val::Arr => {
                    encode::write_array_len(&mut v, 0).unwrap();
                }
            }
        }
        v
    }
    enum Val {
        U(u64),
        B(bool),
        Bin(&'static [u8]),
        S(&'static str),
        Arr,
    }
    use Val::*;

    #[test]
    fn sorts_what_is_not_a_plant_frame() {
        let std = |extra: (&'static str, Val)| {
            map(&[
                ("arbitration_id", U(0x100)),
                ("is_extended_id", B(false)),
                ("data", Bin(&[9])),
                extra,
            ])
        };
        assert_eq!(
            decode(&std(("channel", S("vcan0")))).unwrap(),
            Decoded::Data(Frame::new(0x100, &[9]).unwrap())
        );
        assert_eq!(
            decode(&std(("is_rx", B(true)))).unwrap(),
            Decoded::Data(Frame::new(0x100, &[9]).unwrap())
        );
        assert_eq!(
            decode(&std(("is_remote_frame", B(true)))).unwrap(),
            Decoded::Remote
        );
        let fd1 = Frame::fd(CanId::standard(0x100).unwrap(), &[9], false).unwrap();
        assert_eq!(
            decode(&std(("is_fd", B(true)))).unwrap(),
            Decoded::Data(fd1)
        );
        // The error state indicator of a CAN FD frame is accepted (and not kept).
        assert_eq!(
            decode(&map(&[
                ("arbitration_id", U(0x100)),
                ("is_extended_id", B(false)),
                ("is_fd", B(true)),
                ("error_state_indicator", B(true)),
                ("data", Bin(&[9])),
            ]))
            .unwrap(),
            Decoded::Data(fd1)
        );
        // can.Message defaults to an extended ID.
        assert_eq!(
            decode(&map(&[("arbitration_id", U(0x100)), ("data", Bin(&[]))])).unwrap(),
            Decoded::Data(Frame::classic(ext(0x100), &[]).unwrap())
        );
        let err = decode(&map(&[
            ("arbitration_id", U(0x20)),
            ("is_error_frame", B(true)),
            ("data", Bin(&[0, 4, 0, 0, 0, 0, 0, 0])),
        ]))
        .unwrap();
        assert_eq!(
            err,
            Decoded::Error(BusError {
                class: 0x20,
                data: [0, 4, 0, 0, 0, 0, 0, 0]
            })
        );
    }

    #[test]
    fn rejects_what_can_message_would_reject() {
        let cases: [(Vec<u8>, &str); 16] = [
            (vec![], "not a msgpack map"),
            (vec![0x91, 0x01], "not a msgpack map"),
            (
                map(&[("arbitration_id", U(1)), ("bogus", U(1))]),
                "unknown key",
            ),
            (
                map(&[("is_extended_id", B(false)), ("arbitration_id", U(0x800))]),
                "out of range",
            ),
            (
                map(&[
                    ("dlc", U(2)),
                    ("data", Bin(&[1])),
                    ("is_extended_id", B(false)),
                ]),
                "dlc",
            ),
            (
                map(&[("data", Bin(&[0; 9])), ("is_extended_id", B(false))]),
                "more data",
            ),
            (map(&[("channel", Arr)]), "scalar"),
            (map(&[("data", S("abc"))]), "bin"),
            (map(&[("arbitration_id", U(0x2000_0000))]), "out of range"),
            (
                map(&[("is_fd", B(true)), ("data", Bin(&[0; 65]))]),
                "more data",
            ),
            (
                map(&[("is_fd", B(true)), ("data", Bin(&[0; 9])), ("dlc", U(9))]),
                "no DLC code gives",
            ),
            (
                map(&[("is_fd", B(true)), ("data", Bin(&[0; 63]))]),
                "no DLC code gives",
            ),
            (map(&[("bitrate_switch", B(true))]), "classic frame"),
            (map(&[("error_state_indicator", B(true))]), "classic frame"),
            (
                map(&[("is_remote_frame", B(true)), ("is_fd", B(true))]),
                "remote frame cannot",
            ),
            (
                map(&[("is_remote_frame", B(true)), ("dlc", U(9))]),
                "more data",
            ),
        ];
        for (bytes, why) in cases {
            let e = decode(&bytes).unwrap_err();
            assert!(e.0.contains(why), "{bytes:02x?}: {e:?} should say {why}");
        }
        let mut ok = hex(PYTHON_CAN_0X123);
        ok.push(0xc0);
        assert_eq!(decode(&ok).unwrap_err().0, "trailing bytes after the map");
        for reference in [PYTHON_CAN_0X123, PYTHON_CAN_FD64_EXT] {
            let ok = hex(reference);
            for cut in 0..ok.len() {
                assert!(
                    decode(&ok[..cut]).is_err(),
                    "accepted a datagram cut at {cut}"
                );
            }
        }
    }

    proptest! {
        #[test]
        fn never_panics_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = decode(&bytes);
        }

        #[test]
        fn round_trips_every_classic_frame(id in 0u32..=0x7FF, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let f = Frame::new(id, &data).unwrap();
            let mut buf = [0u8; MAX_DATAGRAM_OUT];
            let n = encode(&f, SystemTime::now(), &mut buf);
            prop_assert_eq!(decode(&buf[..n]), Ok(Decoded::Data(f)));
        }

        #[test]
        fn round_trips_every_fd_and_extended_frame(
            extended in any::<bool>(),
            raw in 0u32..=0x1FFF_FFFF,
            len in proptest::sample::select(crate::can::FD_LENGTHS.to_vec()),
            fill in any::<u8>(),
            fd in any::<bool>(),
            brs in any::<bool>(),
        ) {
            let id = if extended { ext(raw) } else { CanId::standard((raw & 0x7FF) as u16).unwrap() };
            let data: Vec<u8> = (0..len).map(|i| fill.wrapping_add(i as u8)).collect();
            let f = if fd || len > 8 {
                Frame::fd(id, &data, brs).unwrap()
            } else {
                Frame::classic(id, &data).unwrap()
            };
            let mut buf = [0u8; MAX_DATAGRAM_OUT];
            let n = encode(&f, SystemTime::now(), &mut buf);
            prop_assert_eq!(decode(&buf[..n]), Ok(Decoded::Data(f)));
        }
    }
}
