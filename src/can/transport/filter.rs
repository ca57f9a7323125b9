//! Which 11-bit IDs the plant reads.

use crate::can::frame::MAX_STANDARD_ID;

/// A set of 11-bit IDs: a 2048-bit map, so a lookup is one shift and costs no allocation.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct IdFilter {
    bits: [u64; 32],
}

impl IdFilter {
    /// Every 11-bit ID.
    pub fn all() -> Self {
        Self { bits: [!0; 32] }
    }

    /// Exactly these IDs (an empty list reads no data frames at all).
    pub fn only(ids: &[crate::can::CanId]) -> Self {
        let mut f = Self { bits: [0; 32] };
        for id in ids.iter().filter(|id| !id.is_extended()) {
            let id = id.raw() as u16;
            f.bits[usize::from(id >> 6)] |= 1 << (id & 63);
        }
        f
    }

    /// Whether `id` passes. IDs above 0x7FF never do.
    pub fn contains(&self, id: u32) -> bool {
        id <= u32::from(MAX_STANDARD_ID) && self.bits[(id >> 6) as usize] & (1 << (id & 63)) != 0
    }

    /// Whether every 11-bit ID passes.
    pub fn is_all(&self) -> bool {
        self.bits.iter().all(|w| *w == !0)
    }

    /// The IDs that pass, ascending.
    pub fn ids(&self) -> impl Iterator<Item = u16> + '_ {
        (0..=MAX_STANDARD_ID).filter(|id| self.contains(u32::from(*id)))
    }
}

impl std::fmt::Debug for IdFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_all() {
            return f.write_str("IdFilter(all)");
        }
        f.debug_set()
            .entries(self.ids().map(|id| format!("0x{id:03X}")))
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_exactly_the_given_ids() {
        let std = |i| crate::can::CanId::standard(i).unwrap();
        let f = IdFilter::only(&[std(0x000), std(0x100), std(0x7FF)]);
        assert!(f.contains(0x000) && f.contains(0x100) && f.contains(0x7FF));
        assert!(!f.contains(0x101) && !f.contains(0x800) && !f.contains(0x1234_5678));
        assert_eq!(f.ids().collect::<Vec<_>>(), vec![0x000, 0x100, 0x7FF]);
        assert!(!f.is_all());
        assert!(IdFilter::all().is_all() && IdFilter::all().contains(0x555));
        assert!(!IdFilter::all().contains(0x800));
        assert_eq!(IdFilter::only(&[]).ids().count(), 0);
    }
}
