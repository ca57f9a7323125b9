//! `rollplant test merge`: the shards' JSON reports read from files and folders, merged
//! ([`crate::campaign::merge`]) and written as `rollplant test` writes a report.

use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{html, output};
use crate::campaign::merge::{merge, read_report};
use crate::commands::ShardsNotMerged;

/// Options of `rollplant test merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// The shards' JSON reports (`--json-out FILE`, or `--json` printed into a file): files,
    /// or folders whose `*.json` files (at any depth) are all read, e.g. the folder a CI job
    /// downloaded the shards' artifacts into.
    #[arg(value_name = "DIR|FILE", required = true)]
    pub inputs: Vec<PathBuf>,
    /// Write the merged verdicts as JUnit XML (its folder is created; the --report index links
    /// it).
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Write the merged HTML report (index.html: every case and varied case; the plots and logs
    /// stay in each shard's own --report) into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Print the merged results as one JSON object (that of one unsharded run, wall times
    /// apart).
    #[arg(long)]
    pub json: bool,
    /// Write the merged results as one JSON object to this file too (its folder is created).
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
}

/// The JSON files `path` names: itself, or every `*.json` under it (sorted).
fn json_files(path: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !meta.is_dir() {
        out.push(path.to_owned());
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .with_context(|| format!("cannot read {}", path.display()))?;
    entries.sort();
    for p in entries {
        if p.is_dir() {
            json_files(&p, out)?;
        } else if p.extension().is_some_and(|e| e == "json") {
            out.push(p);
        }
    }
    Ok(())
}

/// Reads and merges the shards' reports, then writes the merged one.
fn merged(a: &MergeArgs) -> anyhow::Result<crate::campaign::CampaignReport> {
    let mut files = Vec::new();
    for p in &a.inputs {
        let before = files.len();
        json_files(p, &mut files)?;
        if files.len() == before {
            anyhow::bail!("{}: no *.json file in it", p.display());
        }
    }
    let mut reports = Vec::with_capacity(files.len());
    for f in files {
        let text =
            std::fs::read_to_string(&f).with_context(|| format!("cannot read {}", f.display()))?;
        let report = read_report(&text).with_context(|| {
            format!(
                "{}: not the JSON of `rollplant test --shard K/N --json`",
                f.display()
            )
        })?;
        reports.push((f.display().to_string(), report));
    }
    Ok(merge(reports)?)
}

/// `rollplant test merge`: exit status 0 when every case passed, 1 when any failed, 2 when the
/// shards cannot be merged.
pub(super) fn command(a: MergeArgs) -> anyhow::Result<()> {
    let report = merged(&a).map_err(|e| e.context(ShardsNotMerged))?;
    let to = output::Outputs {
        junit: a.junit.as_deref(),
        html: a.report.as_deref(),
        json_out: a.json_out.as_deref(),
        json: a.json,
    };
    output::publish(&report, &to, html::Written::default())
}
