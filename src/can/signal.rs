//! One DBC signal's place in a frame and its scaling: raw bits <-> physical value.
//!
//! Any signal a DBC can describe: Intel (little-endian, `@1`) or Motorola (big-endian, `@0`)
//! byte order, 1-64 bits, unsigned, signed (two's complement) or IEEE float/double
//! (`SIG_VALTYPE_`), anywhere in a frame of up to 64 bytes. Where the bits sit is resolved once,
//! when the layout is built, to a run of at most 9 bytes and a shift, and (for a run of at most 8
//! bytes in a frame of 8 or more) to an 8-byte window read as one integer, so reading and writing
//! is a load, a shift and a mask: no allocation, no panics (a buffer too short for the signal reads
//! as 0 and is left alone on write).

/// How a signal's bits are ordered (the DBC's `@1` / `@0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ByteOrder {
    /// Little-endian (`@1`): the start bit is the least significant bit.
    Intel,
    /// Big-endian (`@0`): the start bit is the most significant bit, in the DBC's sawtooth
    /// numbering (bit 7 of byte 0 is bit 7, bit 0 of byte 1 is bit 8).
    Motorola,
}

/// What the raw bits hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueKind {
    /// An unsigned integer (`+`).
    Unsigned,
    /// A two's-complement integer (`-`).
    Signed,
    /// An IEEE 754 single (`SIG_VALTYPE_ ... : 1`), 32 bits.
    Float32,
    /// An IEEE 754 double (`SIG_VALTYPE_ ... : 2`), 64 bits.
    Float64,
}

/// Where a signal sits in the frame and how its raw value maps to a physical value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalLayout {
    start_bit: u16,
    bits: u8,
    order: ByteOrder,
    kind: ValueKind,
    factor: f64,
    offset: f64,
    range: Option<(f64, f64)>,
    /// First byte of the run that holds the signal.
    first_byte: u8,
    /// Bytes in that run (1-9).
    n_bytes: u8,
    /// Shift of the signal's least significant bit within the run read as one integer.
    shift: u8,
    /// The fast path: an 8-byte window of the frame that holds the whole run (its first byte,
    /// and the shift of the signal's least significant bit in the window read as one `u64` in
    /// the signal's byte order), when the frame has 8 bytes or more and the run at most 8.
    window: Option<(u8, u8)>,
}

/// Why a layout could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LayoutError {
    /// Zero bits, more than 64, or a float whose length is not 32 / 64.
    #[error("a {kind:?} signal cannot have {bits} bits")]
    BadLength {
        /// The value kind.
        kind: ValueKind,
        /// The length.
        bits: u16,
    },
    /// The bits run past the end of the frame.
    #[error("bits do not fit a {len}-byte frame (start bit {start_bit}, {bits} bits)")]
    OutsideFrame {
        /// The DBC start bit.
        start_bit: u16,
        /// The length.
        bits: u16,
        /// The frame length, bytes.
        len: usize,
    },
    /// The factor is zero or not finite, or the offset is not finite.
    #[error("scaling ({factor},{offset}) is not usable")]
    BadScaling {
        /// The factor.
        factor: f64,
        /// The offset.
        offset: f64,
    },
}

impl SignalLayout {
    /// Builds a layout for a frame of `frame_len` bytes. `range` is the DBC's `[min|max]`
    /// (`None` for `[0|0]`, which DBC tools read as "not given").
    pub fn new(
        (start_bit, bits): (u16, u16),
        order: ByteOrder,
        kind: ValueKind,
        (factor, offset): (f64, f64),
        range: Option<(f64, f64)>,
        frame_len: usize,
    ) -> Result<Self, LayoutError> {
        let length_ok = match kind {
            ValueKind::Unsigned | ValueKind::Signed => (1..=64).contains(&bits),
            ValueKind::Float32 => bits == 32,
            ValueKind::Float64 => bits == 64,
        };
        if !length_ok {
            return Err(LayoutError::BadLength { kind, bits });
        }
        if !(factor.is_finite() && factor != 0.0 && offset.is_finite()) {
            return Err(LayoutError::BadScaling { factor, offset });
        }
        let outside = LayoutError::OutsideFrame {
            start_bit,
            bits,
            len: frame_len,
        };
        let (start, len) = (usize::from(start_bit), usize::from(bits));
        // Positions of the least and most significant bits: for Intel in little-endian bit
        // numbering, for Motorola in big-endian numbering (bit 0 = bit 7 of byte 0).
        let (first, last, shift) = match order {
            ByteOrder::Intel => {
                let last_bit = start + len - 1;
                (start / 8, last_bit / 8, start % 8)
            }
            ByteOrder::Motorola => {
                let msb = (start / 8) * 8 + (7 - start % 8);
                let lsb = msb + len - 1;
                (msb / 8, lsb / 8, 7 - lsb % 8)
            }
        };
        if last >= frame_len {
            return Err(outside);
        }
        let range = range.filter(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo <= hi);
        let n = last - first + 1;
        let window = (frame_len >= 8 && n <= 8).then(|| {
            let w = first.min(frame_len - 8);
            let shift_in_window = match order {
                ByteOrder::Intel => 8 * (first - w) + shift,
                ByteOrder::Motorola => 8 * (w + 8 - (last + 1)) + shift,
            };
            (w as u8, shift_in_window as u8)
        });
        Ok(Self {
            start_bit,
            bits: bits as u8,
            order,
            kind,
            factor,
            offset,
            range,
            first_byte: first as u8,
            n_bytes: n as u8,
            shift: shift as u8,
            window,
        })
    }

    /// The DBC start bit.
    pub fn start_bit(&self) -> u16 {
        self.start_bit
    }

    /// Length in bits.
    pub fn bits(&self) -> u8 {
        self.bits
    }

    /// Byte order.
    pub fn byte_order(&self) -> ByteOrder {
        self.order
    }

    /// What the raw bits hold.
    pub fn kind(&self) -> ValueKind {
        self.kind
    }

    /// Whether the raw value is a signed integer.
    pub fn is_signed(&self) -> bool {
        self.kind == ValueKind::Signed
    }

    /// Whether the raw value is an IEEE float or double.
    pub fn is_float(&self) -> bool {
        matches!(self.kind, ValueKind::Float32 | ValueKind::Float64)
    }

    /// Physical value of one raw step.
    pub fn factor(&self) -> f64 {
        self.factor
    }

    /// Physical value of raw 0.
    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// The DBC's `[min|max]`, if given.
    pub fn range(&self) -> Option<(f64, f64)> {
        self.range
    }

    /// Whether `value` lies within the DBC's `[min|max]` (always, when none is given; never
    /// for NaN).
    pub fn in_range(&self, value: f64) -> bool {
        match self.range {
            Some((lo, hi)) => value >= lo && value <= hi,
            None => !value.is_nan(),
        }
    }

    /// The bytes of the frame the signal touches (the first index and one past the last).
    pub fn byte_span(&self) -> (usize, usize) {
        let first = usize::from(self.first_byte);
        (first, first + usize::from(self.n_bytes))
    }

    fn mask(&self) -> u64 {
        if self.bits == 64 {
            u64::MAX
        } else {
            (1u64 << self.bits) - 1
        }
    }

    fn run(&self, data: &[u8]) -> Option<u128> {
        let (a, b) = self.byte_span();
        let bytes = data.get(a..b)?;
        Some(match self.order {
            ByteOrder::Intel => bytes
                .iter()
                .rev()
                .fold(0u128, |acc, &x| (acc << 8) | u128::from(x)),
            ByteOrder::Motorola => bytes
                .iter()
                .fold(0u128, |acc, &x| (acc << 8) | u128::from(x)),
        })
    }

    /// The window's 8 bytes as one integer in the signal's byte order, when `data` holds them.
    fn window_of(&self, data: &[u8]) -> Option<(usize, u64, u32)> {
        let (w, shift) = self.window?;
        let w = usize::from(w);
        let bytes: [u8; 8] = data.get(w..w + 8)?.try_into().ok()?;
        let word = match self.order {
            ByteOrder::Intel => u64::from_le_bytes(bytes),
            ByteOrder::Motorola => u64::from_be_bytes(bytes),
        };
        Some((w, word, u32::from(shift)))
    }

    /// The signal's raw bits, right-aligned (0 if `data` is too short).
    pub fn get_bits(&self, data: &[u8]) -> u64 {
        if let Some((_, word, shift)) = self.window_of(data) {
            return (word >> shift) & self.mask();
        }
        self.run(data)
            .map_or(0, |run| ((run >> self.shift) as u64) & self.mask())
    }

    /// Writes the low `bits` bits of `raw` into the signal's place; other bits are kept.
    /// Values that do not fit wrap (that is what counters want).
    pub fn put_bits(&self, data: &mut [u8], raw: u64) {
        if let Some((w, word, shift)) = self.window_of(data) {
            let mask = self.mask() << shift;
            let word = (word & !mask) | ((raw << shift) & mask);
            let bytes = match self.order {
                ByteOrder::Intel => word.to_le_bytes(),
                ByteOrder::Motorola => word.to_be_bytes(),
            };
            data[w..w + 8].copy_from_slice(&bytes);
            return;
        }
        let Some(run) = self.run(data) else {
            return;
        };
        let mask = u128::from(self.mask()) << self.shift;
        let run = (run & !mask) | ((u128::from(raw) << self.shift) & mask);
        let (a, b) = self.byte_span();
        let bytes = &mut data[a..b];
        let n = bytes.len();
        for (i, byte) in bytes.iter_mut().enumerate() {
            let k = match self.order {
                ByteOrder::Intel => i,
                ByteOrder::Motorola => n - 1 - i,
            };
            *byte = (run >> (8 * k)) as u8;
        }
    }

    /// The raw integer (sign-extended when signed). For floats, the bits as an integer.
    pub fn get_raw(&self, data: &[u8]) -> i64 {
        self.sign_extend(self.get_bits(data))
    }

    /// `field` (the signal's bits) as the raw integer: sign-extended when signed.
    fn sign_extend(&self, field: u64) -> i64 {
        if self.kind == ValueKind::Signed && self.bits < 64 {
            let shift = 64 - u32::from(self.bits);
            ((field << shift) as i64) >> shift
        } else {
            field as i64
        }
    }

    /// Smallest raw integer the bits can hold.
    pub fn raw_min(&self) -> i64 {
        match self.kind {
            ValueKind::Signed if self.bits < 64 => -(1i64 << (self.bits - 1)),
            ValueKind::Signed => i64::MIN,
            _ => 0,
        }
    }

    /// Largest raw integer the bits can hold (for a 64-bit unsigned signal `i64::MAX`: the
    /// codec does not use the top half of such a signal).
    pub fn raw_max(&self) -> i64 {
        match self.kind {
            ValueKind::Signed => (self.mask() >> 1) as i64,
            _ if self.bits == 64 => i64::MAX,
            _ => self.mask() as i64,
        }
    }

    /// The physical values the raw integers can reach, low to high (whatever the factor's
    /// sign). For floats, the whole real line.
    pub fn raw_span(&self) -> (f64, f64) {
        if self.is_float() {
            return (f64::NEG_INFINITY, f64::INFINITY);
        }
        let a = self.raw_to_physical(self.raw_min());
        let b = self.raw_to_physical(self.raw_max());
        (a.min(b), a.max(b))
    }

    /// Physical value of a raw integer: `raw * factor + offset` (the operations cantools uses).
    pub fn raw_to_physical(&self, raw: i64) -> f64 {
        raw as f64 * self.factor + self.offset
    }

    /// Raw integer nearest to `value`, saturated to the raw range. Rounds half to even like
    /// Python's `round`, so ties encode as cantools encodes them. NaN encodes as raw 0.
    pub fn physical_to_raw(&self, value: f64) -> i64 {
        let raw = ((value - self.offset) / self.factor).round_ties_even();
        if raw.is_nan() {
            return 0;
        }
        // `as` saturates at the i64 limits; the clamp brings it to the signal's own limits.
        (raw as i64).clamp(self.raw_min(), self.raw_max())
    }

    /// Reads the physical value.
    pub fn get(&self, data: &[u8]) -> f64 {
        let bits = self.get_bits(data);
        match self.kind {
            ValueKind::Unsigned | ValueKind::Signed => self.raw_to_physical(self.sign_extend(bits)),
            ValueKind::Float32 => {
                f64::from(f32::from_bits(bits as u32)) * self.factor + self.offset
            }
            ValueKind::Float64 => f64::from_bits(bits) * self.factor + self.offset,
        }
    }

    /// Writes a physical value; integers saturate to what the bits can hold (never wrap).
    pub fn put(&self, data: &mut [u8], value: f64) {
        let bits = match self.kind {
            ValueKind::Unsigned | ValueKind::Signed => self.physical_to_raw(value) as u64,
            ValueKind::Float32 => {
                u64::from((((value - self.offset) / self.factor) as f32).to_bits())
            }
            ValueKind::Float64 => ((value - self.offset) / self.factor).to_bits(),
        };
        self.put_bits(data, bits);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intel(start: u16, bits: u16, kind: ValueKind, factor: f64) -> SignalLayout {
        SignalLayout::new(
            (start, bits),
            ByteOrder::Intel,
            kind,
            (factor, 0.0),
            None,
            8,
        )
        .unwrap()
    }

    fn motorola(start: u16, bits: u16, kind: ValueKind, len: usize) -> SignalLayout {
        SignalLayout::new(
            (start, bits),
            ByteOrder::Motorola,
            kind,
            (1.0, 0.0),
            None,
            len,
        )
        .unwrap()
    }

    #[test]
    fn signed_20_bit_round_trip_and_sign_extension() {
        let s = intel(0, 20, ValueKind::Signed, 0.001);
        let mut d = [0xFFu8; 8];
        s.put(&mut d, -12.345);
        assert_eq!(s.get_raw(&d), -12345);
        assert!((s.get(&d) + 12.345).abs() < 1e-9);
        // Bits outside the signal are untouched.
        assert_eq!(d[3..], [0xFF; 5]);
        assert_eq!(d[2] & 0xF0, 0xF0);
    }

    #[test]
    fn motorola_bits_land_where_the_dbc_says() {
        // A 12-bit big-endian signal starting (MSB) at bit 7 of byte 0: bytes 0 and the high
        // nibble of byte 1.
        let s = motorola(7, 12, ValueKind::Unsigned, 8);
        let mut d = [0u8; 8];
        s.put_bits(&mut d, 0xABC);
        assert_eq!(&d[..2], &[0xAB, 0xC0]);
        assert_eq!(s.get_bits(&d), 0xABC);
        // MSB at bit 3 of byte 1 (start bit 11), 16 bits: low nibble of byte 1, byte 2, high
        // nibble of byte 3.
        let s = motorola(11, 16, ValueKind::Unsigned, 8);
        let mut d = [0u8; 8];
        s.put_bits(&mut d, 0x1234);
        assert_eq!(&d[1..4], &[0x01, 0x23, 0x40]);
        assert_eq!(s.byte_span(), (1, 4));
        // A 64-bit Motorola signal that does not start on a byte boundary spans 9 bytes.
        let s = motorola(3, 64, ValueKind::Unsigned, 16);
        let mut d = [0u8; 16];
        s.put_bits(&mut d, u64::MAX);
        assert_eq!(s.get_bits(&d), u64::MAX);
        assert_eq!(
            &d[..10],
            &[0x0F, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xF0, 0x00]
        );
    }

    #[test]
    fn intel_signal_across_many_bytes_of_an_fd_frame() {
        let s = SignalLayout::new(
            (500, 12),
            ByteOrder::Intel,
            ValueKind::Signed,
            (1.0, 0.0),
            None,
            64,
        )
        .unwrap();
        let mut d = [0u8; 64];
        s.put(&mut d, -2.0);
        assert_eq!(s.get(&d), -2.0);
        assert_eq!(d[62], 0xE0);
        assert_eq!(d[63], 0xFF);
    }

    #[test]
    fn floats_and_doubles() {
        let f = intel(0, 32, ValueKind::Float32, 1.0);
        let mut d = [0u8; 8];
        f.put(&mut d, 1.5);
        assert_eq!(&d[..4], &1.5f32.to_le_bytes());
        assert_eq!(f.get(&d), 1.5);
        let g = motorola(7, 64, ValueKind::Float64, 8);
        g.put(&mut d, -0.1);
        assert_eq!(d, (-0.1f64).to_be_bytes());
        assert_eq!(g.get(&d), -0.1);
        assert!(
            SignalLayout::new(
                (0, 16),
                ByteOrder::Intel,
                ValueKind::Float32,
                (1.0, 0.0),
                None,
                8
            )
            .is_err()
        );
    }

    #[test]
    fn negative_factor_and_offset() {
        let s = SignalLayout::new(
            (8, 8),
            ByteOrder::Intel,
            ValueKind::Unsigned,
            (-0.5, 40.0),
            Some((-87.5, 40.0)),
            8,
        )
        .unwrap();
        let mut d = [0u8; 8];
        s.put(&mut d, 30.0);
        assert_eq!(d[1], 20);
        assert_eq!(s.get(&d), 30.0);
        assert_eq!(s.raw_span(), (-87.5, 40.0));
    }

    #[test]
    fn saturates_instead_of_wrapping() {
        let s = intel(8, 16, ValueKind::Signed, 0.25);
        let mut d = [0u8; 8];
        s.put(&mut d, 1e12);
        assert_eq!(s.get_raw(&d), i64::from(i16::MAX));
        s.put(&mut d, -1e12);
        assert_eq!(s.get_raw(&d), i64::from(i16::MIN));
        s.put(&mut d, f64::INFINITY);
        assert_eq!(s.get_raw(&d), i64::from(i16::MAX));
        s.put(&mut d, f64::NAN);
        assert_eq!(s.get_raw(&d), 0);
        let u = intel(0, 8, ValueKind::Unsigned, 1.0);
        u.put(&mut d, -3.0);
        assert_eq!(u.get_raw(&d), 0);
    }

    #[test]
    fn the_window_reads_and_writes_what_the_byte_run_does() {
        // Every place a signal can sit in frames of 8, 12 and 64 bytes, both byte orders: the
        // 8-byte window (the fast path) and the byte run give the same bits, and write the same
        // frame, on a frame of arbitrary bytes.
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let mut windowed = 0;
        for len in [8usize, 12, 64] {
            for order in [ByteOrder::Intel, ByteOrder::Motorola] {
                for start in 0..(8 * len) as u16 {
                    for bits in 1..=64u16 {
                        let Ok(fast) = SignalLayout::new(
                            (start, bits),
                            order,
                            ValueKind::Unsigned,
                            (1.0, 0.0),
                            None,
                            len,
                        ) else {
                            continue;
                        };
                        let slow = SignalLayout {
                            window: None,
                            ..fast
                        };
                        windowed += usize::from(fast.window.is_some());
                        let data: Vec<u8> = (0..len).map(|_| next() as u8).collect();
                        assert_eq!(
                            fast.get_bits(&data),
                            slow.get_bits(&data),
                            "{order:?} start {start} bits {bits} in {len} bytes"
                        );
                        let raw = next();
                        let (mut a, mut b) = (data.clone(), data);
                        fast.put_bits(&mut a, raw);
                        slow.put_bits(&mut b, raw);
                        assert_eq!(a, b, "{order:?} start {start} bits {bits} in {len} bytes");
                    }
                }
            }
        }
        assert!(windowed > 50_000, "only {windowed} layouts took the window");
    }

    #[test]
    fn put_bits_wraps_for_counters() {
        let c = intel(48, 4, ValueKind::Unsigned, 1.0);
        let mut d = [0u8; 8];
        c.put_bits(&mut d, 17);
        assert_eq!(c.get_raw(&d), 1);
        assert_eq!(d[6], 0x01);
    }

    #[test]
    fn ties_round_to_even_like_python() {
        let s = intel(0, 16, ValueKind::Signed, 0.25);
        assert_eq!(s.physical_to_raw(0.125), 0);
        assert_eq!(s.physical_to_raw(0.375), 2);
        assert_eq!(s.physical_to_raw(-0.125), 0);
    }

    #[test]
    fn full_width_signals() {
        let s = intel(0, 64, ValueKind::Signed, 1.0);
        let mut d = [0u8; 8];
        s.put_bits(&mut d, i64::MIN as u64);
        assert_eq!(s.get_raw(&d), i64::MIN);
        let u = intel(0, 64, ValueKind::Unsigned, 1.0);
        u.put(&mut d, 1e30);
        assert_eq!(u.get_raw(&d), i64::MAX);
    }

    #[test]
    fn rejects_layouts_outside_the_frame_and_short_buffers_are_harmless() {
        let bad = |start, bits, order, len| {
            SignalLayout::new(
                (start, bits),
                order,
                ValueKind::Unsigned,
                (1.0, 0.0),
                None,
                len,
            )
        };
        assert!(bad(60, 8, ByteOrder::Intel, 8).is_err());
        assert!(bad(0, 0, ByteOrder::Intel, 8).is_err());
        assert!(bad(7, 65, ByteOrder::Intel, 16).is_err());
        // Motorola: MSB at bit 63 (byte 7 bit 7) with 2 bits runs into byte 8.
        assert!(bad(56, 2, ByteOrder::Motorola, 8).is_err());
        assert!(bad(63, 8, ByteOrder::Motorola, 8).is_ok());
        assert!(
            SignalLayout::new(
                (0, 8),
                ByteOrder::Intel,
                ValueKind::Unsigned,
                (0.0, 0.0),
                None,
                8
            )
            .is_err()
        );
        let s = bad(56, 8, ByteOrder::Intel, 8).unwrap();
        let mut short = [0xAAu8; 3];
        assert_eq!(s.get(&short), 0.0);
        s.put(&mut short, 5.0);
        assert_eq!(short, [0xAA; 3]);
    }
}
