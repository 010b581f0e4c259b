//! `hvs merge`: the shards of a batch put together. Records are deduplicated by (episode, law),
//! so merging a shard twice counts it once; shards of another scenario or seed are refused. The
//! merged reports equal those of the same batch run on one machine.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use hvs_sim::Scenario;

use super::record::{self, EpisodeRecord, Manifest};
use super::{report, summary, write_reports};
use crate::Outcome;
use crate::cli::MergeArgs;

/// The manifests and record files in `dir` (whole batches and shards).
fn batch_files(dir: &Path) -> anyhow::Result<Vec<(PathBuf, Option<PathBuf>)>> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let mut found = Vec::new();
    for entry in entries {
        let path = entry?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let is_manifest =
            name == "batch.json" || (name.starts_with("batch.shard-") && name.ends_with(".json"));
        if is_manifest {
            let records = dir.join(
                name.replacen("batch", "episodes", 1)
                    .replace(".json", ".jsonl"),
            );
            found.push((path.clone(), records.exists().then_some(records)));
        }
    }
    found.sort();
    Ok(found)
}

/// Runs `hvs merge`.
pub fn run(args: &MergeArgs, out: &mut dyn Write) -> anyhow::Result<Outcome> {
    if let Some(r) = args.min_success
        && !(0.0..=1.0).contains(&r)
    {
        bail!("--min-success {r}: must be 0 to 1");
    }
    let mut manifest: Option<Manifest> = None;
    let mut records: Vec<EpisodeRecord> = Vec::new();
    let mut parts = 0;
    for dir in &args.dirs {
        let files = batch_files(dir)?;
        if files.is_empty() {
            bail!(
                "{} holds no batch (no batch.json or batch.shard-*.json)",
                dir.display()
            );
        }
        for (m_path, r_path) in files {
            let m = record::read_manifest(&m_path)?;
            match &manifest {
                None => manifest = Some(m.clone()),
                Some(first) => {
                    if !first.same_batch(&m) {
                        bail!(
                            "{} is a batch of `{}` (settings {}) seed {}, the others of `{}` (settings {}) seed {}: not one batch",
                            m_path.display(),
                            m.scenario,
                            m.scenario_fingerprint,
                            m.seed,
                            first.scenario,
                            first.scenario_fingerprint,
                            first.seed
                        );
                    }
                    if first.runs != m.runs || first.methods != m.methods {
                        bail!(
                            "{}: {} runs of {:?}, the others {} runs of {:?}: not one batch",
                            m_path.display(),
                            m.runs,
                            m.methods,
                            first.runs,
                            first.methods
                        );
                    }
                }
            }
            if let Some(r) = r_path {
                records.extend(record::read_records(&r)?.0);
            }
            parts += 1;
        }
    }
    let Some(mut manifest) = manifest else {
        bail!("no batch to merge");
    };
    manifest.shard = [0, 1];
    let records = record::dedup(records)?;
    let records: Vec<EpisodeRecord> = records
        .into_iter()
        .filter(|r| r.index < manifest.episodes() && manifest.methods.contains(&r.method))
        .collect();
    let dir = &args.out;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let merged_manifest = dir.join("batch.json");
    if merged_manifest.exists() && !args.force {
        let old = record::read_manifest(&merged_manifest)?;
        if !old.same_batch(&manifest) {
            bail!(
                "{} holds another batch (`{}`, seed {}); pass --force to replace it",
                dir.display(),
                old.scenario,
                old.seed
            );
        }
    }
    let name = if manifest.scenario_file.is_empty() {
        hvs_assets::BATCH_SCENARIO_TOML_NAME
    } else {
        &manifest.scenario_file
    };
    let scenario = Scenario::from_toml(&manifest.scenario_toml, name)?;
    record::write_atomically(
        &merged_manifest,
        &format!("{}\n", serde_json::to_string_pretty(&manifest)?),
    )?;
    record::write_sorted(&dir.join("episodes.jsonl"), &records)?;
    let rep = report::report(&manifest, &records);
    write_reports(dir, &scenario, &manifest, &records, &rep)?;
    writeln!(
        out,
        "hvs merge: {parts} part(s), {} records of `{}` seed {}{}, wrote {}",
        records.len(),
        manifest.scenario,
        manifest.seed,
        if rep.missing > 0 {
            format!(", {} episode records missing", rep.missing)
        } else {
            String::new()
        },
        dir.display()
    )?;
    summary(out, &rep, args.min_success)
}
