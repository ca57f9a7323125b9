//! End-to-end protection of STEER_CMD, ABAR_CMD and ROLL_STATE: a 4-bit alive counter and a
//! CRC-8/SAE-J1850 checksum in byte 7 over bytes 0-6.
//!
//! CRC-8/SAE-J1850: width 8, polynomial 0x1D, initial value 0xFF, no reflection, final XOR
//! 0xFF; check value over ASCII `123456789` is 0x4B. The DBC's comments say the same for ECU
//! authors.

/// Byte that holds the checksum in a protected frame.
pub const CHECKSUM_BYTE: usize = 7;

/// Counter values wrap after this many frames.
pub const COUNTER_MODULO: u8 = 16;

const POLY: u8 = 0x1D;

const TABLE: [u8; 256] = {
    let mut table = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// CRC-8/SAE-J1850 of `bytes`.
pub fn crc8_sae_j1850(bytes: &[u8]) -> u8 {
    let crc = bytes
        .iter()
        .fold(0xFFu8, |crc, &b| TABLE[usize::from(crc ^ b)]);
    crc ^ 0xFF
}

/// The checksum a protected frame must carry in byte 7.
pub fn checksum(data: &[u8; 8]) -> u8 {
    crc8_sae_j1850(&data[..CHECKSUM_BYTE])
}

/// Writes the checksum into byte 7 (after every other signal, the counter included, is written).
pub fn protect(data: &mut [u8; 8]) {
    data[CHECKSUM_BYTE] = checksum(data);
}

/// Checks byte 7; on mismatch returns `(expected, found)`.
pub fn verify(data: &[u8; 8]) -> Result<(), (u8, u8)> {
    let expected = checksum(data);
    let found = data[CHECKSUM_BYTE];
    if expected == found {
        Ok(())
    } else {
        Err((expected, found))
    }
}

/// The counter value that follows `counter`.
pub fn next_counter(counter: u8) -> u8 {
    (counter.wrapping_add(1)) % COUNTER_MODULO
}

/// How a received counter relates to the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CounterStep {
    /// Exactly one more (mod 16): no frame lost.
    Next,
    /// The same value again: the sender is stuck or the frame is a duplicate.
    Repeated,
    /// Any other step: `lost` frames are missing in between (mod 16, so 1-14).
    Jumped {
        /// Frames missing between the two, if the counter did not wrap more than once.
        lost: u8,
    },
}

/// Classifies the step from `previous` to `current` (both taken mod 16).
pub fn counter_step(previous: u8, current: u8) -> CounterStep {
    let delta = current.wrapping_sub(previous) % COUNTER_MODULO;
    match delta {
        0 => CounterStep::Repeated,
        1 => CounterStep::Next,
        d => CounterStep::Jumped { lost: d - 1 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bitwise(bytes: &[u8]) -> u8 {
        let mut crc = 0xFFu8;
        for &b in bytes {
            crc ^= b;
            for _ in 0..8 {
                crc = if crc & 0x80 != 0 {
                    (crc << 1) ^ POLY
                } else {
                    crc << 1
                };
            }
        }
        crc ^ 0xFF
    }

    #[test]
    fn check_value_of_the_catalogue() {
        assert_eq!(crc8_sae_j1850(b"123456789"), 0x4B);
        assert_eq!(crc8_sae_j1850(&[0; 7]), 0x0A);
        assert_eq!(crc8_sae_j1850(&[]), 0x00);
    }

    #[test]
    fn table_agrees_with_the_bitwise_definition() {
        let mut seed = 0x1234_5678u32;
        for len in 0..=7 {
            for _ in 0..200 {
                let bytes: Vec<u8> = (0..len)
                    .map(|_| {
                        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                        (seed >> 24) as u8
                    })
                    .collect();
                assert_eq!(crc8_sae_j1850(&bytes), bitwise(&bytes), "{bytes:02X?}");
            }
        }
    }

    #[test]
    fn protect_then_verify_and_detect_single_bit_errors() {
        let mut d = [0x12, 0x34, 0x56, 0x78, 0x9A, 0xBC, 0x05, 0];
        protect(&mut d);
        assert_eq!(verify(&d), Ok(()));
        for bit in 0..64 {
            let mut bad = d;
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(verify(&bad).is_err(), "bit {bit} flip not detected");
        }
    }

    #[test]
    fn counter_steps() {
        assert_eq!(next_counter(15), 0);
        assert_eq!(counter_step(15, 0), CounterStep::Next);
        assert_eq!(counter_step(3, 4), CounterStep::Next);
        assert_eq!(counter_step(4, 4), CounterStep::Repeated);
        assert_eq!(counter_step(4, 7), CounterStep::Jumped { lost: 2 });
        assert_eq!(counter_step(4, 3), CounterStep::Jumped { lost: 14 });
        // Out-of-range inputs are taken mod 16 rather than trusted.
        assert_eq!(counter_step(20, 5), CounterStep::Next);
    }
}
