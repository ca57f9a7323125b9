//! How long a frame holds the bus, with worst-case bit stuffing, and the bus load of a set of
//! periodic messages or of a log.
//!
//! Classic CAN (ISO 11898-1): a frame with `s` data bytes has `g + 8 s + 13` bits, `g` = 34
//! for an 11-bit identifier and 54 for a 29-bit one (SOF to the CRC; the 13 are the CRC
//! delimiter, ACK slot and delimiter, the 7-bit EOF and the 3-bit intermission, which are never
//! stuffed), and at worst one stuff bit after every four bits of the stuffed part:
//! `floor((g + 8 s - 1) / 4)` (Davis, Burns, Bril and Lukkien, "Controller Area Network (CAN)
//! schedulability analysis: refuted, revisited and revised", Real-Time Systems 35, 2007, eq. 4).
//! Eight bytes with a standard identifier: 111 bits, 135 at worst.
//!
//! CAN FD (ISO 11898-1:2015): the arbitration field (SOF, identifier, RRS, IDE, FDF, res, BRS:
//! 17 bits standard, 36 extended, dynamically stuffed) and the end (ACK slot and delimiter, EOF,
//! intermission: 12 bits) at the nominal rate; with the bit-rate switch the rest at the data
//! rate: ESI and DLC (5 bits) and the data (dynamically stuffed), the stuff count (4 bits), the
//! CRC (17 bits up to 16 data bytes, 21 above) with its fixed stuff bits (one before the stuff
//! count and one after every 4 bits: 6 for CRC-17, 7 for CRC-21), and the CRC delimiter. Without
//! the switch every bit is at the nominal rate. The dynamic stuffing of the data phase is
//! bounded as in the classic frame, `ceil((5 + 8 s) / 4)`, which counts the stuff bit the
//! arbitration field's last bits may force at the switch.

/// A bus's bit rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bitrate {
    /// The nominal (arbitration) rate, bit/s.
    pub nominal_bps: f64,
    /// The data phase's rate of CAN FD frames with the bit-rate switch, bit/s (`None`: the
    /// nominal rate).
    pub data_bps: Option<f64>,
}

/// The bits a frame takes on the wire at worst, at each rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameBits {
    /// Bits at the nominal rate.
    pub nominal: u32,
    /// Bits at the data rate (0 for a classic frame or an FD frame without the switch).
    pub data: u32,
}

impl FrameBits {
    /// A frame of `len` data bytes: classic or FD, standard or extended identifier, with or
    /// without the bit-rate switch (ignored for a classic frame).
    pub fn worst_case(len: usize, extended: bool, fd: bool, brs: bool) -> Self {
        let bytes = len as u32;
        if !fd {
            let g = if extended { 54 } else { 34 };
            let stuffed = g + 8 * bytes;
            return Self {
                nominal: stuffed + 13 + (stuffed - 1) / 4,
                data: 0,
            };
        }
        let arbitration = if extended { 36 } else { 17 };
        let nominal = arbitration + (arbitration - 1) / 4 + 12;
        let payload = 5 + 8 * bytes;
        let (crc, fixed) = if bytes <= 16 { (17, 6) } else { (21, 7) };
        let data = payload + payload.div_ceil(4) + 4 + crc + fixed + 1;
        if brs {
            Self { nominal, data }
        } else {
            Self {
                nominal: nominal + data,
                data: 0,
            }
        }
    }

    /// The time on the bus at `rate`, s.
    pub fn seconds(&self, rate: &Bitrate) -> f64 {
        f64::from(self.nominal) / rate.nominal_bps
            + f64::from(self.data) / rate.data_bps.unwrap_or(rate.nominal_bps)
    }
}

/// The worst-case load of a message sent every `period_s`, as a fraction of the bus's time.
pub fn message_load(bits: FrameBits, period_s: f64, rate: &Bitrate) -> f64 {
    bits.seconds(rate) / period_s
}

/// The load the frames of a log put on the bus over `duration_s`, each at its worst-case
/// length, as a fraction of the bus's time.
pub fn log_load<'a>(
    frames: impl IntoIterator<Item = &'a super::Frame>,
    duration_s: f64,
    rate: &Bitrate,
) -> f64 {
    frames
        .into_iter()
        .map(|f| {
            FrameBits::worst_case(f.len(), f.is_extended(), f.is_fd(), f.bitrate_switch())
                .seconds(rate)
        })
        .sum::<f64>()
        / duration_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_frames_have_the_textbook_lengths() {
        // Davis et al. 2007: 8 bytes, 11-bit ID: 111 bits unstuffed, 135 at worst; 29-bit: 160.
        assert_eq!(FrameBits::worst_case(8, false, false, false).nominal, 135);
        assert_eq!(FrameBits::worst_case(8, true, false, false).nominal, 160);
        // No data: 47 bits unstuffed, 8 stuff bits at worst.
        assert_eq!(FrameBits::worst_case(0, false, false, false).nominal, 55);
        let rate = Bitrate {
            nominal_bps: 500_000.0,
            data_bps: None,
        };
        // 135 bits at 500 kbit/s: 270 us; every 1 ms that is 27 % of the bus.
        let bits = FrameBits::worst_case(8, false, false, false);
        assert!((bits.seconds(&rate) - 270e-6).abs() < 1e-12);
        assert!((message_load(bits, 1e-3, &rate) - 0.27).abs() < 1e-12);
    }

    #[test]
    fn fd_frames_split_their_bits_between_the_two_rates() {
        let with = FrameBits::worst_case(64, false, true, true);
        let without = FrameBits::worst_case(64, false, true, false);
        // 17 + 4 + 12 nominal; 5 + 512 data bits, 130 stuff bits at worst, 4 + 21 + 7 + 1.
        assert_eq!(
            with,
            FrameBits {
                nominal: 33,
                data: 680
            }
        );
        assert_eq!(without.nominal, with.nominal + with.data);
        assert_eq!(without.data, 0);
        // Up to 16 bytes the CRC is 17 bits with 6 fixed stuff bits.
        let short = FrameBits::worst_case(16, false, true, true);
        assert_eq!(short.data, 133 + 34 + 4 + 17 + 6 + 1);
        // An extended identifier lengthens the arbitration field only.
        let ext = FrameBits::worst_case(64, true, true, true);
        assert_eq!((ext.nominal, ext.data), (36 + 8 + 12, with.data));
        // At 500 kbit/s and 2 Mbit/s the switched frame is far shorter than the unswitched.
        let rate = Bitrate {
            nominal_bps: 500_000.0,
            data_bps: Some(2_000_000.0),
        };
        assert!((with.seconds(&rate) - (33.0 / 5e5 + 680.0 / 2e6)).abs() < 1e-15);
        assert!(without.seconds(&rate) > 3.0 * with.seconds(&rate));
    }
}
