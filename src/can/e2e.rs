//! End-to-end protection: an alive counter and a checksum byte, by one of a few named profiles.
//!
//! The checksum covers every data byte of the message (its DBC length) except the checksum
//! byte itself, in order, after every other signal (the counter included) is written:
//! - `crc8_sae_j1850`: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, not reflected; check
//!   value of `123456789` 0x4B). rollplant's own DBC uses it, with the checksum in byte 7.
//! - `autosar_p1`: AUTOSAR E2E Profile 1, DataID mode BOTH: CRC-8 poly 0x1D with init and xorout
//!   0x00 over the DataID's low byte, its high byte, then the data. The counter counts 0-14.
//! - `autosar_p2`: AUTOSAR E2E Profile 2: CRC-8H2F (CRC-8/AUTOSAR: poly 0x2F, init 0xFF, xorout
//!   0xFF) over the data, then the DataID of the current counter value from a list of 16.
//! - `xor8`: the XOR of the data bytes. `sum8`: their sum modulo 256.
//!
//! The CRCs come from the `crc` crate's catalogue;
//! `tests/e2e_autosar.rs` checks both AUTOSAR profiles against the `autosar-e2e` Python package.

use crc::{CRC_8_AUTOSAR, CRC_8_GSM_A, CRC_8_SAE_J1850, Crc};

const SAE_J1850: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);
/// AUTOSAR E2E Profile 1's CRC: SAE J1850's polynomial with init and xorout 0, which the
/// catalogue calls CRC-8/GSM-A.
const P1: Crc<u8> = Crc::<u8>::new(&CRC_8_GSM_A);
const P2: Crc<u8> = Crc::<u8>::new(&CRC_8_AUTOSAR);

#[cfg(test)]
thread_local! {
    /// Checksums computed by [`Protection::checksum`] on this thread (unit tests only).
    static COMPUTED: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// How many checksums [`Protection::checksum`] has computed on this thread: a test hook, in
/// unit-test builds only, for tests that count the checksum work of a receive pass.
#[cfg(test)]
pub(crate) fn checksums_computed() -> u64 {
    COMPUTED.with(std::cell::Cell::get)
}

/// Which checksum a protected message carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// No checksum (a counter may still be supervised).
    None,
    /// CRC-8/SAE-J1850.
    Crc8SaeJ1850,
    /// AUTOSAR E2E Profile 1 (DataID mode BOTH).
    AutosarP1,
    /// AUTOSAR E2E Profile 2.
    AutosarP2,
    /// XOR of the bytes.
    Xor8,
    /// Sum of the bytes modulo 256.
    Sum8,
}

impl Profile {
    /// The name used in bus profiles.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Crc8SaeJ1850 => "crc8_sae_j1850",
            Self::AutosarP1 => "autosar_p1",
            Self::AutosarP2 => "autosar_p2",
            Self::Xor8 => "xor8",
            Self::Sum8 => "sum8",
        }
    }

    /// Whether the profile uses a DataID (`data_id` for P1, `data_ids` for P2).
    pub fn uses_data_id(self) -> bool {
        matches!(self, Self::AutosarP1 | Self::AutosarP2)
    }
}

/// A resolved protection: profile, where the checksum byte is, the DataIDs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Protection {
    /// The profile.
    pub profile: Profile,
    /// Index of the checksum byte (`None` with [`Profile::None`]).
    pub checksum_byte: Option<usize>,
    /// Profile 1's 16-bit DataID.
    pub data_id: u16,
    /// Profile 2's DataID per counter value.
    pub data_ids: [u8; 16],
}

impl Protection {
    /// The checksum of `data` (the message's bytes) with the given counter value; 0 without a
    /// checksum byte.
    pub fn checksum(&self, data: &[u8], counter: u64) -> u8 {
        let Some(k) = self.checksum_byte.filter(|&k| k < data.len()) else {
            return 0;
        };
        #[cfg(test)]
        COMPUTED.with(|c| c.set(c.get() + 1));
        let (before, rest) = data.split_at(k);
        let after = &rest[1..];
        match self.profile {
            Profile::None => 0,
            Profile::Crc8SaeJ1850 => {
                let mut d = SAE_J1850.digest();
                d.update(before);
                d.update(after);
                d.finalize()
            }
            Profile::AutosarP1 => {
                let mut d = P1.digest();
                d.update(&self.data_id.to_le_bytes());
                d.update(before);
                d.update(after);
                d.finalize()
            }
            Profile::AutosarP2 => {
                let mut d = P2.digest();
                d.update(before);
                d.update(after);
                d.update(&[self.data_ids[(counter % 16) as usize]]);
                d.finalize()
            }
            Profile::Xor8 => before.iter().chain(after).fold(0, |a, &b| a ^ b),
            Profile::Sum8 => before
                .iter()
                .chain(after)
                .fold(0u8, |a, &b| a.wrapping_add(b)),
        }
    }

    /// Writes the checksum byte (after every other signal is written).
    pub fn seal(&self, data: &mut [u8], counter: u64) {
        if let Some(k) = self.checksum_byte.filter(|&k| k < data.len()) {
            data[k] = self.checksum(data, counter);
        }
    }

    /// Checks the checksum byte; on mismatch returns `(expected, found)`.
    pub fn verify(&self, data: &[u8], counter: u64) -> Result<(), (u8, u8)> {
        let Some(k) = self.checksum_byte.filter(|&k| k < data.len()) else {
            return Ok(());
        };
        let expected = self.checksum(data, counter);
        if data[k] == expected {
            Ok(())
        } else {
            Err((expected, data[k]))
        }
    }

    /// How many values the counter of a `bits`-bit signal takes under this profile (Profile 1
    /// counts 0-14; the others use every value).
    pub fn counter_modulo(&self, bits: u8) -> u64 {
        let full = if bits >= 64 { u64::MAX } else { 1u64 << bits };
        match self.profile {
            Profile::AutosarP1 if bits == 4 => 15,
            _ => full,
        }
    }
}

/// CRC-8/SAE-J1850 of `bytes` (rollplant's own DBC's checksum, for ECU authors and tests).
pub fn crc8_sae_j1850(bytes: &[u8]) -> u8 {
    SAE_J1850.checksum(bytes)
}

/// How a received counter relates to the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CounterStep {
    /// Advanced by one: no frame lost.
    Next,
    /// The same value again: the sender is stuck or the frame is a duplicate.
    Repeated,
    /// Any other step: `lost` frames are missing in between (modulo the counter's range).
    Jumped {
        /// Frames missing between the two, if the counter did not wrap more than once.
        lost: u64,
    },
}

/// Classifies the step from `previous` to `current`, both taken modulo `modulo`.
pub fn counter_step(previous: u64, current: u64, modulo: u64) -> CounterStep {
    let m = modulo.max(1);
    let delta = (current % m + m - previous % m) % m;
    match delta {
        0 => CounterStep::Repeated,
        1 => CounterStep::Next,
        d => CounterStep::Jumped { lost: d - 1 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bitwise(bytes: &[u8], poly: u8, init: u8, xorout: u8) -> u8 {
        let mut crc = init;
        for &b in bytes {
            crc ^= b;
            for _ in 0..8 {
                crc = if crc & 0x80 != 0 {
                    (crc << 1) ^ poly
                } else {
                    crc << 1
                };
            }
        }
        crc ^ xorout
    }

    fn protection(profile: Profile, checksum_byte: usize) -> Protection {
        Protection {
            profile,
            checksum_byte: Some(checksum_byte),
            data_id: 0x1234,
            data_ids: std::array::from_fn(|k| 0x10 + k as u8),
        }
    }

    #[test]
    fn check_values_of_the_catalogue() {
        assert_eq!(crc8_sae_j1850(b"123456789"), 0x4B);
        assert_eq!(crc8_sae_j1850(&[0; 7]), 0x0A);
        assert_eq!(P1.checksum(b"123456789"), 0x37);
        assert_eq!(P2.checksum(b"123456789"), 0xDF);
    }

    #[test]
    fn crcs_agree_with_the_bitwise_definitions() {
        let mut seed = 0x1234_5678u32;
        for len in 0..=20 {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (seed >> 24) as u8
                })
                .collect();
            assert_eq!(crc8_sae_j1850(&bytes), bitwise(&bytes, 0x1D, 0xFF, 0xFF));
            assert_eq!(P1.checksum(&bytes), bitwise(&bytes, 0x1D, 0, 0));
            assert_eq!(P2.checksum(&bytes), bitwise(&bytes, 0x2F, 0xFF, 0xFF));
        }
    }

    #[test]
    fn rollplant_layout_matches_the_documented_example() {
        // 10.0 deg with counter 1 is 100#1027000000000149 (README).
        let p = protection(Profile::Crc8SaeJ1850, 7);
        let mut d = [0x10, 0x27, 0, 0, 0, 0, 0x01, 0];
        p.seal(&mut d, 1);
        assert_eq!(d[7], 0x49);
        assert_eq!(p.verify(&d, 1), Ok(()));
    }

    #[test]
    fn autosar_profiles_as_computed_by_the_autosar_e2e_package() {
        // Values from autosar-e2e 1.0.0: e2e_p01_protect(d, 0x1234) and
        // e2e_p02_protect(d, bytes(range(0x10, 0x20))) with increment_counter=False.
        let mut d = [0, 0x03, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66];
        protection(Profile::AutosarP1, 0).seal(&mut d, 3);
        assert_eq!(d[0], 0x7A);
        let mut d = [0, 0x03, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66];
        protection(Profile::AutosarP2, 0).seal(&mut d, 3);
        assert_eq!(d[0], 0x6D);
    }

    #[test]
    fn every_profile_detects_single_bit_errors() {
        for profile in [
            Profile::Crc8SaeJ1850,
            Profile::AutosarP1,
            Profile::AutosarP2,
        ] {
            let p = protection(profile, 7);
            let mut d = [0x12, 0x34, 0x56, 0x78, 0x9A, 0xBC, 0x05, 0];
            p.seal(&mut d, 5);
            assert_eq!(p.verify(&d, 5), Ok(()));
            for bit in 0..64 {
                let mut bad = d;
                bad[bit / 8] ^= 1 << (bit % 8);
                assert!(p.verify(&bad, 5).is_err(), "{profile:?} bit {bit}");
            }
        }
        let x = protection(Profile::Xor8, 2);
        let mut d = [0x0F, 0xF0, 0, 0x01];
        x.seal(&mut d, 0);
        assert_eq!(d[2], 0xFE);
        let s = protection(Profile::Sum8, 0);
        let mut d = [0, 0xFF, 0x02];
        s.seal(&mut d, 0);
        assert_eq!(d[0], 0x01);
    }

    #[test]
    fn counter_steps() {
        assert_eq!(counter_step(15, 0, 16), CounterStep::Next);
        assert_eq!(counter_step(3, 4, 16), CounterStep::Next);
        assert_eq!(counter_step(4, 4, 16), CounterStep::Repeated);
        assert_eq!(counter_step(4, 7, 16), CounterStep::Jumped { lost: 2 });
        assert_eq!(counter_step(4, 3, 16), CounterStep::Jumped { lost: 14 });
        assert_eq!(counter_step(14, 0, 15), CounterStep::Next);
        assert_eq!(counter_step(20, 5, 16), CounterStep::Next);
        assert_eq!(protection(Profile::AutosarP1, 0).counter_modulo(4), 15);
        assert_eq!(protection(Profile::AutosarP2, 0).counter_modulo(4), 16);
        assert_eq!(protection(Profile::None, 0).counter_modulo(8), 256);
    }
}
