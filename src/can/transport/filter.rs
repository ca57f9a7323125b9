//! Which identifiers, standard (11-bit) and extended (29-bit), the plant reads.

use crate::can::frame::{CanId, MAX_EXTENDED_ID, MAX_STANDARD_ID};

const STANDARD_WORDS: usize = (MAX_STANDARD_ID as usize + 1) / 64;

/// The extended half of a filter.
#[derive(Clone, PartialEq, Eq)]
enum Extended {
    /// Every 29-bit identifier.
    All,
    /// These, ascending and without duplicates (looked up by binary search).
    Only(Box<[u32]>),
}

/// A set of CAN identifiers. Standard IDs are a 2048-bit map (a lookup is one shift); extended
/// IDs are all of them or a sorted list (a lookup is a binary search). Built once, when a
/// transport is opened; [`contains`](Self::contains) never allocates.
#[derive(Clone, PartialEq, Eq)]
pub struct IdFilter {
    standard: [u64; STANDARD_WORDS],
    extended: Extended,
}

impl IdFilter {
    /// Every standard and every extended identifier.
    pub fn all() -> Self {
        Self {
            standard: [!0; STANDARD_WORDS],
            extended: Extended::All,
        }
    }

    /// Exactly these identifiers (an empty list reads no data frames at all). Duplicates are
    /// fine. A standard and an extended ID with the same number are different entries.
    pub fn only(ids: &[CanId]) -> Self {
        let mut standard = [0; STANDARD_WORDS];
        let mut extended = Vec::new();
        for id in ids {
            if id.is_extended() {
                extended.push(id.raw());
            } else {
                let raw = id.raw() as usize;
                standard[raw >> 6] |= 1 << (raw & 63);
            }
        }
        extended.sort_unstable();
        extended.dedup();
        Self {
            standard,
            extended: Extended::Only(extended.into_boxed_slice()),
        }
    }

    /// Whether `id` passes. No allocation; O(1) for a standard ID, O(log n) for an extended one.
    pub fn contains(&self, id: CanId) -> bool {
        let raw = id.raw();
        if id.is_extended() {
            match &self.extended {
                Extended::All => raw <= MAX_EXTENDED_ID,
                Extended::Only(list) => list.binary_search(&raw).is_ok(),
            }
        } else {
            raw <= u32::from(MAX_STANDARD_ID)
                && self.standard[(raw >> 6) as usize] & (1 << (raw & 63)) != 0
        }
    }

    /// Whether every standard and every extended identifier passes.
    pub fn is_all(&self) -> bool {
        self.extended == Extended::All && self.standard.iter().all(|w| *w == !0)
    }

    /// The identifiers that pass: the standard ones ascending, then the extended ones
    /// ascending. For [`IdFilter::all`] that is 2^11 + 2^29 items; check
    /// [`is_all`](Self::is_all) first.
    pub fn ids(&self) -> impl Iterator<Item = CanId> + '_ {
        let standard = (0..=MAX_STANDARD_ID)
            .filter_map(CanId::standard)
            .filter(|id| self.contains(*id));
        let (all, list): (Option<std::ops::RangeInclusive<u32>>, &[u32]) = match &self.extended {
            Extended::All => (Some(0..=MAX_EXTENDED_ID), &[]),
            Extended::Only(list) => (None, list),
        };
        standard.chain(
            all.into_iter()
                .flatten()
                .chain(list.iter().copied())
                .filter_map(CanId::extended),
        )
    }
}

impl std::fmt::Debug for IdFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_all() {
            return f.write_str("IdFilter(all)");
        }
        let mut set = f.debug_set();
        set.entries(
            (0..=MAX_STANDARD_ID)
                .filter_map(CanId::standard)
                .filter(|id| self.contains(*id)),
        );
        match &self.extended {
            Extended::All => set.entry(&format_args!("every extended ID")),
            Extended::Only(list) => set.entries(list.iter().copied().filter_map(CanId::extended)),
        };
        set.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn std_id(raw: u16) -> CanId {
        CanId::standard(raw).unwrap()
    }

    fn ext(raw: u32) -> CanId {
        CanId::extended(raw).unwrap()
    }

    #[test]
    fn holds_exactly_the_given_standard_ids() {
        let f = IdFilter::only(&[std_id(0x000), std_id(0x100), std_id(0x7FF)]);
        assert!(f.contains(std_id(0x000)) && f.contains(std_id(0x100)));
        assert!(f.contains(std_id(0x7FF)));
        assert!(!f.contains(std_id(0x101)) && !f.contains(ext(0x1234_5678)));
        assert_eq!(
            f.ids().collect::<Vec<_>>(),
            vec![std_id(0x000), std_id(0x100), std_id(0x7FF)]
        );
        assert!(!f.is_all());
        assert_eq!(IdFilter::only(&[]).ids().count(), 0);
        assert!(!IdFilter::only(&[]).contains(std_id(0)));
        assert!(!IdFilter::only(&[]).contains(ext(0)));
    }

    #[test]
    fn standard_and_extended_with_the_same_number_are_different() {
        let f = IdFilter::only(&[ext(0x100), std_id(0x200)]);
        assert!(f.contains(ext(0x100)) && !f.contains(std_id(0x100)));
        assert!(f.contains(std_id(0x200)) && !f.contains(ext(0x200)));
    }

    #[test]
    fn holds_extended_ids_sorted_without_duplicates() {
        let f = IdFilter::only(&[
            ext(0x1FFF_FFFF),
            ext(0x18DA_F110),
            std_id(0x7FF),
            ext(0x0),
            ext(0x18DA_F110),
        ]);
        for id in [ext(0x1FFF_FFFF), ext(0x18DA_F110), ext(0), std_id(0x7FF)] {
            assert!(f.contains(id), "{id}");
        }
        for id in [ext(0x18DA_F111), ext(1), ext(0x7FF), std_id(0)] {
            assert!(!f.contains(id), "{id}");
        }
        assert_eq!(
            f.ids().collect::<Vec<_>>(),
            vec![std_id(0x7FF), ext(0), ext(0x18DA_F110), ext(0x1FFF_FFFF)]
        );
        assert_eq!(
            format!("{f:?}"),
            "{7FF, 00000000, 18DAF110, 1FFFFFFF}",
            "Debug names both kinds as candump writes them"
        );
    }

    #[test]
    fn all_takes_every_id_of_both_kinds() {
        let all = IdFilter::all();
        assert!(all.is_all());
        for id in [
            std_id(0),
            std_id(0x555),
            std_id(0x7FF),
            ext(0),
            ext(0x1FFF_FFFF),
        ] {
            assert!(all.contains(id), "{id}");
        }
        let mut ids = all.ids();
        assert_eq!(ids.next(), Some(std_id(0)));
        assert_eq!(
            ids.nth(0x7FF),
            Some(ext(0)),
            "extended IDs follow the 2048 standard ones"
        );
        assert_eq!(format!("{all:?}"), "IdFilter(all)");
        // Every standard ID listed one by one is not "all": the extended ones are missing.
        let every_standard: Vec<CanId> = (0..=0x7FF).map(std_id).collect();
        assert!(!IdFilter::only(&every_standard).is_all());
    }
}
