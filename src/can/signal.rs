//! One DBC signal's place in a frame and its scaling: raw bits <-> physical value.
//!
//! Only little-endian (Intel, `@1`) integer signals are supported; the DBC loader rejects
//! anything else at start-up, so these functions never meet a layout they cannot handle.
//! Everything here works on a fixed `[u8; 8]` buffer: no allocation, no panics.

/// Where a signal sits in the frame and how its raw integer maps to a physical value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalLayout {
    start_bit: u8,
    bits: u8,
    signed: bool,
    factor: f64,
    offset: f64,
    min: f64,
    max: f64,
}

impl SignalLayout {
    /// Builds a layout; `None` if the bits do not fit a classic 8-byte frame, the length is 0 or
    /// over 64, or the factor is zero or not finite.
    pub fn new(
        start_bit: u8,
        bits: u8,
        signed: bool,
        (factor, offset): (f64, f64),
        (min, max): (f64, f64),
    ) -> Option<Self> {
        let fits = (1..=64).contains(&bits) && u16::from(start_bit) + u16::from(bits) <= 64;
        let scale_ok = factor.is_finite() && factor != 0.0 && offset.is_finite();
        (fits && scale_ok && min.is_finite() && max.is_finite()).then_some(Self {
            start_bit,
            bits,
            signed,
            factor,
            offset,
            min,
            max,
        })
    }

    /// First bit (DBC numbering: bit 0 is the least significant bit of byte 0).
    pub fn start_bit(&self) -> u8 {
        self.start_bit
    }

    /// Length in bits.
    pub fn bits(&self) -> u8 {
        self.bits
    }

    /// Whether the raw value is two's complement.
    pub fn is_signed(&self) -> bool {
        self.signed
    }

    /// Physical value of one raw step.
    pub fn factor(&self) -> f64 {
        self.factor
    }

    /// Physical value of raw 0.
    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// The DBC's `[min|max]`: the physical range a receiver accepts.
    pub fn range(&self) -> (f64, f64) {
        (self.min, self.max)
    }

    /// Whether `value` lies within the DBC's `[min|max]` (false for NaN).
    pub fn in_range(&self, value: f64) -> bool {
        value >= self.min && value <= self.max
    }

    fn mask(&self) -> u64 {
        if self.bits == 64 {
            u64::MAX
        } else {
            (1u64 << self.bits) - 1
        }
    }

    /// Smallest raw value the bits can hold.
    pub fn raw_min(&self) -> i64 {
        if self.signed {
            if self.bits == 64 {
                i64::MIN
            } else {
                -(1i64 << (self.bits - 1))
            }
        } else {
            0
        }
    }

    /// Largest raw value the bits can hold (for a 64-bit unsigned signal, `i64::MAX`: the codec
    /// does not use the top half of such a signal).
    pub fn raw_max(&self) -> i64 {
        if self.signed {
            (self.mask() >> 1) as i64
        } else if self.bits == 64 {
            i64::MAX
        } else {
            self.mask() as i64
        }
    }

    /// The physical values of [`raw_min`](Self::raw_min) and [`raw_max`](Self::raw_max) (in that
    /// order, so reversed for a negative factor).
    pub fn raw_span(&self) -> (f64, f64) {
        (
            self.raw_to_physical(self.raw_min()),
            self.raw_to_physical(self.raw_max()),
        )
    }

    /// Reads the raw value (sign-extended when signed).
    pub fn get_raw(&self, data: &[u8; 8]) -> i64 {
        let word = u64::from_le_bytes(*data);
        let field = (word >> self.start_bit) & self.mask();
        if self.signed && self.bits < 64 {
            let shift = 64 - u32::from(self.bits);
            ((field << shift) as i64) >> shift
        } else {
            field as i64
        }
    }

    /// Writes the low bits of `raw` into the signal's place; other bits are kept. Values that do
    /// not fit wrap (that is what counters want); use [`put`](Self::put) for saturation.
    pub fn put_raw(&self, data: &mut [u8; 8], raw: i64) {
        let mask = self.mask() << self.start_bit;
        let word = u64::from_le_bytes(*data);
        let field = ((raw as u64) << self.start_bit) & mask;
        *data = ((word & !mask) | field).to_le_bytes();
    }

    /// Physical value of a raw value: `raw * factor + offset` (the same operations cantools uses).
    pub fn raw_to_physical(&self, raw: i64) -> f64 {
        raw as f64 * self.factor + self.offset
    }

    /// Raw value nearest to `value`, saturated to the raw range. Rounds half to even like Python's
    /// `round`, so ties encode as cantools encodes them. NaN encodes as raw 0.
    pub fn physical_to_raw(&self, value: f64) -> i64 {
        let raw = ((value - self.offset) / self.factor).round_ties_even();
        if raw.is_nan() {
            return 0;
        }
        // `as` saturates at the i64 limits; the clamp brings it to the signal's own limits.
        (raw as i64).clamp(self.raw_min(), self.raw_max())
    }

    /// Reads the physical value.
    pub fn get(&self, data: &[u8; 8]) -> f64 {
        self.raw_to_physical(self.get_raw(data))
    }

    /// Writes a physical value, saturated to what the bits can hold (never wrapped).
    pub fn put(&self, data: &mut [u8; 8], value: f64) {
        self.put_raw(data, self.physical_to_raw(value));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(start: u8, bits: u8, signed: bool, factor: f64) -> SignalLayout {
        SignalLayout::new(start, bits, signed, (factor, 0.0), (-1e9, 1e9)).unwrap()
    }

    #[test]
    fn signed_20_bit_round_trip_and_sign_extension() {
        let s = layout(0, 20, true, 0.001);
        let mut d = [0xFFu8; 8];
        s.put(&mut d, -12.345);
        assert_eq!(s.get_raw(&d), -12345);
        assert!((s.get(&d) + 12.345).abs() < 1e-9);
        // Bits outside the signal are untouched.
        assert_eq!(d[3..], [0xFF; 5]);
        assert_eq!(d[2] & 0xF0, 0xF0);
    }

    #[test]
    fn saturates_instead_of_wrapping() {
        let s = layout(8, 16, true, 0.25);
        let mut d = [0u8; 8];
        s.put(&mut d, 1e12);
        assert_eq!(s.get_raw(&d), i64::from(i16::MAX));
        s.put(&mut d, -1e12);
        assert_eq!(s.get_raw(&d), i64::from(i16::MIN));
        s.put(&mut d, f64::INFINITY);
        assert_eq!(s.get_raw(&d), i64::from(i16::MAX));
        s.put(&mut d, f64::NAN);
        assert_eq!(s.get_raw(&d), 0);
        let u = layout(0, 8, false, 1.0);
        u.put(&mut d, -3.0);
        assert_eq!(u.get_raw(&d), 0);
    }

    #[test]
    fn put_raw_wraps_for_counters() {
        let c = layout(48, 4, false, 1.0);
        let mut d = [0u8; 8];
        c.put_raw(&mut d, 17);
        assert_eq!(c.get_raw(&d), 1);
        assert_eq!(d[6], 0x01);
    }

    #[test]
    fn ties_round_to_even_like_python() {
        let s = layout(0, 16, true, 0.25);
        assert_eq!(s.physical_to_raw(0.125), 0);
        assert_eq!(s.physical_to_raw(0.375), 2);
        assert_eq!(s.physical_to_raw(-0.125), 0);
    }

    #[test]
    fn full_width_signals() {
        let s = layout(0, 64, true, 1.0);
        let mut d = [0u8; 8];
        s.put_raw(&mut d, i64::MIN);
        assert_eq!(s.get_raw(&d), i64::MIN);
        let u = layout(0, 64, false, 1.0);
        u.put(&mut d, 1e30);
        assert_eq!(u.get_raw(&d), i64::MAX);
    }

    #[test]
    fn rejects_layouts_outside_the_frame() {
        assert!(SignalLayout::new(60, 8, false, (1.0, 0.0), (0.0, 1.0)).is_none());
        assert!(SignalLayout::new(0, 0, false, (1.0, 0.0), (0.0, 1.0)).is_none());
        assert!(SignalLayout::new(0, 8, false, (0.0, 0.0), (0.0, 1.0)).is_none());
    }
}
