//! Shards: a campaign's cases split over machines that never talk to each other (`rollplant
//! test --shard K/N`), each shard's report carrying what [`super::merge`] needs to check them.
//!
//! **The rule.** Cases measured against each other (a relative bound: `below_case`,
//! `not_above_case`, `against`, followed both ways and transitively) form a *group*, and a group
//! runs whole in one shard: no case runs twice, and no bound is resolved across shards (a varied
//! case's group is its variant and the matching variant of the case it names, so the sweep's
//! groups are pairs). The groups that hold a selected case are ordered by the SHA-256 of their
//! first case's name (in suite order; ties by the name), and dealt one by one to the shard with
//! the fewest simulated seconds so far (ties: the lowest K). The slice is so a function of the
//! suite (names, relative bounds, durations) and `--only` alone, the same on every machine and
//! with any `--jobs`; shards differ by at most one group's seconds.
//!
//! ```
//! use rollplant::campaign::shard::Shard;
//! let s: Shard = "2/3".parse().unwrap();
//! assert_eq!((s.index, s.total), (2, 3));
//! assert!("4/3".parse::<Shard>().is_err());
//! ```

use std::collections::HashMap;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::suite::{Case, Suite};

/// Most shards a campaign may be split into.
pub const MAX_SHARDS: usize = 100_000;

/// The environment variables `--shard env` reads, in the order it reads them.
pub const ENV_VARS: [&str; 5] = [
    "ROLLPLANT_SHARD",
    "CI_NODE_INDEX",
    "CI_NODE_TOTAL",
    "JOB_COMPLETION_INDEX",
    "ROLLPLANT_SHARDS",
];

/// One shard of a campaign: the `index`-th (1-based) of `total`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which shard, 1..=total.
    pub index: usize,
    /// How many shards the campaign is split into.
    pub total: usize,
}

/// A shard that cannot be used, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ShardError(pub String);

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.total)
    }
}

/// A whole number, or why `what` (the text's origin) is not one.
fn count(text: &str, what: &str) -> Result<usize, ShardError> {
    text.trim()
        .parse::<usize>()
        .map_err(|_| ShardError(format!("{what}: `{text}` is not a whole number")))
}

impl Shard {
    /// The `index`-th (1-based) of `total` shards; `what` names where the numbers came from.
    pub fn new(index: usize, total: usize, what: &str) -> Result<Self, ShardError> {
        if total == 0 || total > MAX_SHARDS {
            return Err(ShardError(format!(
                "{what}: {total} shards: the number of shards is 1 to {MAX_SHARDS}"
            )));
        }
        if index == 0 || index > total {
            return Err(ShardError(format!(
                "{what}: shard {index} of {total}: K is 1 to {total}"
            )));
        }
        Ok(Self { index, total })
    }

    /// The shard the environment names: `ROLLPLANT_SHARD=K/N` (a GitHub Actions matrix), GitLab
    /// CI's `CI_NODE_INDEX`/`CI_NODE_TOTAL` (`parallel: N`, 1-based), or a Kubernetes Indexed
    /// Job's `JOB_COMPLETION_INDEX` (0-based) with `ROLLPLANT_SHARDS=N` (its `completions`).
    /// `get` looks a variable up. More than one of them set is fine when they agree; none, one
    /// half of a pair, a value out of range or two that disagree is an error naming them.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Self, ShardError> {
        let var = |name: &str| get(name).filter(|v| !v.trim().is_empty());
        let mut found: Vec<(String, Shard)> = Vec::new();
        if let Some(v) = var("ROLLPLANT_SHARD") {
            let what = format!("ROLLPLANT_SHARD={v}");
            let s = v
                .parse::<Shard>()
                .map_err(|e| ShardError(format!("{what}: {e}")))?;
            found.push((what, s));
        }
        match (var("CI_NODE_INDEX"), var("CI_NODE_TOTAL")) {
            (Some(k), Some(n)) => {
                let what = format!("CI_NODE_INDEX={k} CI_NODE_TOTAL={n}");
                let s = Shard::new(
                    count(&k, "CI_NODE_INDEX")?,
                    count(&n, "CI_NODE_TOTAL")?,
                    &what,
                )?;
                found.push((what, s));
            }
            (Some(k), None) => {
                return Err(ShardError(format!(
                    "CI_NODE_INDEX={k} without CI_NODE_TOTAL (GitLab sets both for a `parallel` job)"
                )));
            }
            (None, Some(n)) => {
                return Err(ShardError(format!(
                    "CI_NODE_TOTAL={n} without CI_NODE_INDEX (GitLab sets both for a `parallel` job)"
                )));
            }
            (None, None) => {}
        }
        match (var("JOB_COMPLETION_INDEX"), var("ROLLPLANT_SHARDS")) {
            (Some(k), Some(n)) => {
                let what = format!("JOB_COMPLETION_INDEX={k} ROLLPLANT_SHARDS={n}");
                let index = count(&k, "JOB_COMPLETION_INDEX")?;
                let s =
                    Shard::new(index + 1, count(&n, "ROLLPLANT_SHARDS")?, &what).map_err(|_| {
                        ShardError(format!(
                            "{what}: the 0-based index is 0 to ROLLPLANT_SHARDS - 1 (the Job's \
                             completions), and ROLLPLANT_SHARDS 1 to {MAX_SHARDS}"
                        ))
                    })?;
                found.push((what, s));
            }
            (Some(k), None) => {
                return Err(ShardError(format!(
                    "JOB_COMPLETION_INDEX={k} without ROLLPLANT_SHARDS: set it to the Indexed \
                     Job's `completions`"
                )));
            }
            (None, Some(n)) => {
                return Err(ShardError(format!(
                    "ROLLPLANT_SHARDS={n} without JOB_COMPLETION_INDEX (a Kubernetes Indexed Job \
                     sets it)"
                )));
            }
            (None, None) => {}
        }
        let Some((first_what, first)) = found.first().cloned() else {
            return Err(ShardError(
                "--shard env: none of ROLLPLANT_SHARD (K/N), CI_NODE_INDEX with CI_NODE_TOTAL \
                 (GitLab), JOB_COMPLETION_INDEX with ROLLPLANT_SHARDS (Kubernetes) is set"
                    .into(),
            ));
        };
        if let Some((what, s)) = found.iter().find(|(_, s)| *s != first) {
            return Err(ShardError(format!(
                "{first_what} (shard {first}) and {what} (shard {s}) disagree"
            )));
        }
        Ok(first)
    }
}

impl FromStr for Shard {
    type Err = ShardError;

    /// `K/N`, e.g. `2/3`: the K-th (1-based) of N shards.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let Some((k, n)) = s.split_once('/') else {
            return Err(ShardError(format!(
                "`{s}` is not K/N (e.g. 2/3: the second of three shards)"
            )));
        };
        Shard::new(count(k, "K")?, count(n, "N")?, s)
    }
}

/// The other cases `case`'s expectations are measured against.
pub(super) fn references(case: &Case) -> impl Iterator<Item = &str> {
    case.expect.iter().flat_map(|e| {
        [&e.below_case, &e.not_above_case, &e.against]
            .into_iter()
            .filter_map(|r| r.as_deref())
    })
}

/// The group of each case of `suite` (cases measured against each other, transitively): the
/// suite index of the group's first case.
pub fn groups(suite: &Suite) -> Vec<usize> {
    let index: HashMap<&str, usize> = suite
        .cases
        .iter()
        .enumerate()
        .map(|(k, c)| (c.name.as_str(), k))
        .collect();
    let mut parent: Vec<usize> = (0..suite.cases.len()).collect();
    fn root(parent: &mut [usize], mut k: usize) -> usize {
        while parent[k] != k {
            parent[k] = parent[parent[k]];
            k = parent[k];
        }
        k
    }
    for (k, c) in suite.cases.iter().enumerate() {
        for r in references(c) {
            if let Some(&j) = index.get(r) {
                let (a, b) = (root(&mut parent, k), root(&mut parent, j));
                // The smaller index is the root: the group's first case.
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    (0..suite.cases.len())
        .map(|k| root(&mut parent, k))
        .collect()
}

/// The first 8 bytes of the SHA-256 of `name`, as the rule orders the groups by.
pub fn name_hash(name: &str) -> u64 {
    let digest = Sha256::digest(name.as_bytes());
    u64::from_be_bytes(digest[..8].try_into().expect("8 bytes"))
}

/// The shard (1..=`total`) of each of the `selected` cases of `suite`, by the rule of this
/// module's doc. `selected` are cases of `suite` (by name).
pub fn assign(suite: &Suite, selected: &[&Case], total: usize) -> Vec<usize> {
    let total = total.max(1);
    let group = groups(suite);
    let index: HashMap<&str, usize> = suite
        .cases
        .iter()
        .enumerate()
        .map(|(k, c)| (c.name.as_str(), k))
        .collect();
    let group_of = |c: &Case| index.get(c.name.as_str()).map(|&k| group[k]);
    // Each group's selected simulated seconds.
    let mut weight: HashMap<usize, f64> = HashMap::new();
    for c in selected {
        if let Some(g) = group_of(c) {
            *weight.entry(g).or_default() += c.duration_s;
        }
    }
    let mut order: Vec<(u64, &str, usize, f64)> = weight
        .iter()
        .map(|(&g, &w)| {
            let name = suite.cases[g].name.as_str();
            (name_hash(name), name, g, w)
        })
        .collect();
    order.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)));
    let mut load = vec![0.0_f64; total];
    let mut shard_of: HashMap<usize, usize> = HashMap::new();
    for (_, _, g, w) in order {
        let k = (0..total)
            .min_by(|&a, &b| load[a].total_cmp(&load[b]).then(a.cmp(&b)))
            .expect("at least one shard");
        load[k] += w;
        shard_of.insert(g, k + 1);
    }
    selected
        .iter()
        // A case not of the suite (none is) goes to the first shard.
        .map(|c| {
            group_of(c)
                .and_then(|g| shard_of.get(&g).copied())
                .unwrap_or(1)
        })
        .collect()
}

/// The `selected` cases `shard` owns, in their order, and the position of each in `selected`.
pub fn slice<'a>(
    suite: &Suite,
    selected: &[&'a Case],
    shard: Shard,
) -> (Vec<&'a Case>, Vec<usize>) {
    let shards = assign(suite, selected, shard.total);
    selected
        .iter()
        .zip(shards)
        .enumerate()
        .filter(|(_, (_, s))| *s == shard.index)
        .map(|(k, (c, _))| (*c, k))
        .unzip()
}

/// What a campaign ran, for merging shards: the suite and case list they must share.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SuiteIdentity {
    /// SHA-256 of the suite file's bytes, hex.
    pub suite_sha256: String,
    /// SHA-256 of the selected cases' names in suite order (each its length as 8 bytes
    /// little-endian, then its bytes), hex: the campaign's variant list.
    pub cases_sha256: String,
    /// How many cases were selected (every shard's together).
    pub cases: usize,
    /// The version of rollplant that ran it.
    pub version: String,
    /// SHA-256 of the other files the campaign read ([`setup_sha256`]: the plant config, the
    /// vehicle file, the bus profile and its DBC, the cases' roads), hex: shards that ran
    /// another car or bus are not one campaign.
    #[serde(default)]
    pub setup_sha256: String,
}

/// SHA-256 of `files`, each a name saying what it is and its bytes (`None`: the built-in one,
/// as when no `--vehicle` is given), in the given order, hex: each name, then a 0 for a
/// built-in file or a 1 and the bytes, each part its length as 8 bytes little-endian first.
pub fn setup_sha256(files: &[(&str, Option<&[u8]>)]) -> String {
    let mut h = Sha256::new();
    let mut part = |bytes: &[u8]| {
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    for (name, bytes) in files {
        part(name.as_bytes());
        match bytes {
            None => part(&[0]),
            Some(b) => {
                part(&[1]);
                part(b);
            }
        }
    }
    hex(&h.finalize())
}

/// Lowercase hex of `bytes`.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of `names` as [`SuiteIdentity::cases_sha256`] defines it, hex.
pub fn names_sha256<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    let mut h = Sha256::new();
    for n in names {
        h.update((n.len() as u64).to_le_bytes());
        h.update(n.as_bytes());
    }
    hex(&h.finalize())
}

impl SuiteIdentity {
    /// The identity of a campaign of the `selected` cases of the suite file `suite_file` (its
    /// bytes), run by this build of rollplant.
    pub fn of(suite_file: &[u8], selected: &[&Case]) -> Self {
        Self {
            suite_sha256: hex(&Sha256::digest(suite_file)),
            cases_sha256: names_sha256(selected.iter().map(|c| c.name.as_str())),
            cases: selected.len(),
            version: env!("CARGO_PKG_VERSION").to_owned(),
            setup_sha256: String::new(),
        }
    }
}

/// Which shard a report is, and where its cases go in the whole campaign.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardInfo {
    /// The shard, 1-based.
    pub index: usize,
    /// Of how many.
    pub total: usize,
    /// For each of the report's cases, its position among the campaign's selected cases
    /// (0-based, suite order).
    pub positions: Vec<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::BusProfile;
    use crate::campaign::suite::parse_suite;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| {
            vars.iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| (*v).to_owned())
        }
    }

    fn shard(index: usize, total: usize) -> Shard {
        Shard { index, total }
    }

    #[test]
    fn k_of_n_parses_and_out_of_range_is_refused_with_why() {
        assert_eq!("1/1".parse::<Shard>(), Ok(shard(1, 1)));
        assert_eq!(" 3 / 7".parse::<Shard>(), Ok(shard(3, 7)));
        for (bad, why) in [
            ("0/3", "K is 1 to 3"),
            ("4/3", "K is 1 to 3"),
            ("1/0", "the number of shards is 1 to"),
            ("2", "is not K/N"),
            ("a/3", "`a` is not a whole number"),
            ("-1/3", "is not a whole number"),
        ] {
            let e = bad.parse::<Shard>().unwrap_err().0;
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn the_environment_of_each_ci_engine_names_the_shard() {
        let from = |vars: &[(&str, &str)]| Shard::from_env(env(vars));
        assert_eq!(from(&[("ROLLPLANT_SHARD", "2/3")]), Ok(shard(2, 3)));
        // GitLab: 1-based.
        assert_eq!(
            from(&[("CI_NODE_INDEX", "3"), ("CI_NODE_TOTAL", "3")]),
            Ok(shard(3, 3))
        );
        // Kubernetes: 0-based.
        assert_eq!(
            from(&[("JOB_COMPLETION_INDEX", "0"), ("ROLLPLANT_SHARDS", "4")]),
            Ok(shard(1, 4))
        );
        assert_eq!(
            from(&[("JOB_COMPLETION_INDEX", "3"), ("ROLLPLANT_SHARDS", "4")]),
            Ok(shard(4, 4))
        );
        // Two sources that agree.
        assert_eq!(
            from(&[
                ("ROLLPLANT_SHARD", "2/4"),
                ("JOB_COMPLETION_INDEX", "1"),
                ("ROLLPLANT_SHARDS", "4")
            ]),
            Ok(shard(2, 4))
        );
        for (vars, why) in [
            (&[][..], "none of ROLLPLANT_SHARD"),
            (&[("ROLLPLANT_SHARD", "")][..], "none of ROLLPLANT_SHARD"),
            (&[("CI_NODE_INDEX", "1")][..], "without CI_NODE_TOTAL"),
            (&[("CI_NODE_TOTAL", "3")][..], "without CI_NODE_INDEX"),
            (
                &[("JOB_COMPLETION_INDEX", "1")][..],
                "without ROLLPLANT_SHARDS",
            ),
            (
                &[("ROLLPLANT_SHARDS", "3")][..],
                "without JOB_COMPLETION_INDEX",
            ),
            (
                &[("JOB_COMPLETION_INDEX", "3"), ("ROLLPLANT_SHARDS", "3")][..],
                "JOB_COMPLETION_INDEX=3 ROLLPLANT_SHARDS=3: the 0-based index is 0 to",
            ),
            (
                &[("CI_NODE_INDEX", "0"), ("CI_NODE_TOTAL", "3")][..],
                "shard 0 of 3: K is 1 to 3",
            ),
            (
                &[("CI_NODE_INDEX", "x"), ("CI_NODE_TOTAL", "3")][..],
                "CI_NODE_INDEX: `x` is not a whole number",
            ),
            (&[("ROLLPLANT_SHARD", "5/4")][..], "ROLLPLANT_SHARD=5/4: "),
            (
                &[
                    ("ROLLPLANT_SHARD", "1/3"),
                    ("CI_NODE_INDEX", "2"),
                    ("CI_NODE_TOTAL", "3"),
                ][..],
                "ROLLPLANT_SHARD=1/3 (shard 1/3) and CI_NODE_INDEX=2 CI_NODE_TOTAL=3 (shard 2/3) \
                 disagree",
            ),
        ] {
            let e = from(vars).unwrap_err().0;
            assert!(e.contains(why), "{vars:?}: {e}");
        }
    }

    #[test]
    fn the_name_hash_is_sha256_so_every_machine_orders_alike() {
        // The FIPS 180-2 test vector: SHA-256("abc") = ba7816bf 8f01cfea ...
        assert_eq!(name_hash("abc"), 0xba78_16bf_8f01_cfea);
    }

    /// A suite: a varied pair (active below passive, variant by variant), a case against
    /// another (`against`), and lone cases.
    fn suite() -> Suite {
        let text = r#"
            name = "s"
            [[case]]
            name = "passive"
            maneuver = "paper-fig5"
            bar = "passive"
            duration_s = 1.0
            [case.vary]
            speed_kmh = [50, 60, 70, 80, 90]
            [[case.expect]]
            metric = "rolled_over"
            max = 0
            [[case]]
            name = "active"
            maneuver = "paper-fig5"
            bar = "active"
            duration_s = 1.0
            [case.vary]
            speed_kmh = [50, 60, 70, 80, 90]
            [[case.expect]]
            metric = "max_roll_deg"
            below_case = "passive"
            by_percent = 30
            [[case]]
            name = "base"
            maneuver = "paper-fig5"
            speed_kmh = 75
            bar = "active"
            duration_s = 2.0
            expect = []
            [[case]]
            name = "recovered"
            maneuver = "paper-fig5"
            speed_kmh = 75
            bar = "active"
            duration_s = 2.0
            [[case.expect]]
            metric = "max_roll_diff_deg"
            against = "base"
            max = 0.5
            [[case]]
            name = "lone-1"
            maneuver = "paper-fig5"
            speed_kmh = 75
            bar = "none"
            duration_s = 1.5
            expect = []
            [[case]]
            name = "lone-2"
            maneuver = "paper-fig5"
            speed_kmh = 60
            bar = "none"
            duration_s = 1.5
            expect = []
        "#;
        parse_suite(
            text,
            "s.toml",
            None,
            &BusProfile::embedded().unwrap(),
            0.001,
        )
        .unwrap()
    }

    #[test]
    fn groups_are_the_cases_measured_against_each_other() {
        let s = suite();
        let g = groups(&s);
        let name = |k: usize| s.cases[k].name.as_str();
        assert_eq!(s.cases.len(), 14);
        // active[speed_kmh=v] is in passive[speed_kmh=v]'s group, the first of it.
        for k in 0..5 {
            assert_eq!(g[k], k, "{}", name(k));
            assert_eq!(g[5 + k], k, "{}", name(5 + k));
        }
        assert_eq!((g[10], g[11]), (10, 10), "recovered with base");
        assert_eq!((g[12], g[13]), (12, 13), "lone cases alone");
    }

    #[test]
    fn every_case_is_in_one_shard_with_its_group_and_the_shards_balance() {
        let s = suite();
        let all: Vec<&Case> = s.cases.iter().collect();
        let g = groups(&s);
        for total in 1..=8 {
            let shards = assign(&s, &all, total);
            assert!(shards.iter().all(|&k| (1..=total).contains(&k)));
            for (k, c) in s.cases.iter().enumerate() {
                assert_eq!(shards[k], shards[g[k]], "{} with its group", c.name);
            }
            // The slices partition the cases, in suite order, with their positions.
            let mut seen = vec![0; all.len()];
            for index in 1..=total {
                let (owned, positions) = slice(&s, &all, shard(index, total));
                assert_eq!(owned.len(), positions.len());
                assert!(positions.windows(2).all(|w| w[0] < w[1]));
                for (c, &p) in owned.iter().zip(&positions) {
                    assert_eq!(c.name, s.cases[p].name);
                    seen[p] += 1;
                }
            }
            assert!(seen.iter().all(|&n| n == 1), "{total} shards: {seen:?}");
            // Greedy by simulated seconds: the heaviest and lightest shard differ by at most one
            // group (the heaviest group here is recovered + base, 4 s).
            let mut load = vec![0.0; total];
            for (c, &k) in s.cases.iter().zip(&shards) {
                load[k - 1] += c.duration_s;
            }
            let (lo, hi) = load
                .iter()
                .fold((f64::MAX, 0.0_f64), |(lo, hi), &x| (lo.min(x), hi.max(x)));
            assert!(hi - lo <= 4.0 + 1e-9, "{total} shards: {load:?}");
            // The same suite, the same slices (nothing random).
            assert_eq!(assign(&s, &all, total), shards);
        }
    }

    #[test]
    fn only_the_selected_cases_are_dealt() {
        let s = suite();
        let selected: Vec<&Case> = s
            .cases
            .iter()
            .filter(|c| c.name.contains("active"))
            .collect();
        assert_eq!(selected.len(), 5);
        let mut names: Vec<&str> = (1..=2)
            .flat_map(|k| slice(&s, &selected, shard(k, 2)).0)
            .map(|c| c.name.as_str())
            .collect();
        names.sort_unstable();
        let mut want: Vec<&str> = selected.iter().map(|c| c.name.as_str()).collect();
        want.sort_unstable();
        assert_eq!(names, want);
    }

    #[test]
    fn the_identity_hashes_the_file_and_the_case_list() {
        let s = suite();
        let all: Vec<&Case> = s.cases.iter().collect();
        let a = SuiteIdentity::of(b"text", &all);
        assert_eq!(a.cases, 14);
        assert_eq!(a.version, env!("CARGO_PKG_VERSION"));
        // SHA-256("abc"), the FIPS test vector.
        assert_eq!(
            SuiteIdentity::of(b"abc", &all).suite_sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_ne!(
            SuiteIdentity::of(b"text2", &all).suite_sha256,
            a.suite_sha256
        );
        assert_ne!(
            SuiteIdentity::of(b"text", &all[1..]).cases_sha256,
            a.cases_sha256
        );
        // The names' boundaries count: ["ab", "c"] is not ["a", "bc"].
        assert_ne!(names_sha256(["ab", "c"]), names_sha256(["a", "bc"]));
        // A built-in file is not an empty one, and a file's name counts.
        let v: &[u8] = b"mass = 1";
        let base = setup_sha256(&[("vehicle", Some(v)), ("DBC", None)]);
        assert_eq!(base, setup_sha256(&[("vehicle", Some(v)), ("DBC", None)]));
        assert_ne!(
            base,
            setup_sha256(&[("vehicle", Some(v)), ("DBC", Some(&[]))])
        );
        assert_ne!(
            base,
            setup_sha256(&[("vehicle", Some(b"mass = 2")), ("DBC", None)])
        );
        assert_ne!(base, setup_sha256(&[("vehicl", Some(v)), ("DBC", None)]));
    }
}
