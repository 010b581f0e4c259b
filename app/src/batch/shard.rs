//! Which episodes a shard of a batch runs: `--shard I/K`, or `env` from Slurm's array job or a
//! Kubernetes Indexed Job.

use anyhow::{Context, bail};

/// `I/K`, or `env`: Slurm's array variables, or a Kubernetes Indexed Job's index with `count`.
pub fn parse_shard(
    spec: &str,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> anyhow::Result<[u64; 2]> {
    let number = |name: &str, v: &str| -> anyhow::Result<u64> {
        v.trim()
            .parse::<u64>()
            .with_context(|| format!("{name} = `{v}` is not a whole number"))
    };
    let [i, k] = if spec == "env" {
        if let Some(id) = env("SLURM_ARRAY_TASK_ID") {
            let id = number("SLURM_ARRAY_TASK_ID", &id)?;
            let min = env("SLURM_ARRAY_TASK_MIN")
                .map(|v| number("SLURM_ARRAY_TASK_MIN", &v))
                .transpose()?
                .unwrap_or(0);
            let k = match (env("SLURM_ARRAY_TASK_COUNT"), count) {
                (Some(v), _) => number("SLURM_ARRAY_TASK_COUNT", &v)?,
                (None, Some(k)) => k,
                (None, None) => bail!(
                    "--shard env: SLURM_ARRAY_TASK_ID is set but not SLURM_ARRAY_TASK_COUNT; pass --shard-count"
                ),
            };
            [id.checked_sub(min).unwrap_or(u64::MAX), k]
        } else if let Some(index) = env("JOB_COMPLETION_INDEX") {
            let Some(k) = count else {
                bail!("--shard env with JOB_COMPLETION_INDEX (Kubernetes) needs --shard-count K");
            };
            [number("JOB_COMPLETION_INDEX", &index)?, k]
        } else {
            bail!(
                "--shard env: neither SLURM_ARRAY_TASK_ID (Slurm array job) nor JOB_COMPLETION_INDEX (Kubernetes Indexed Job) is set"
            );
        }
    } else {
        let Some((i, k)) = spec.split_once('/') else {
            bail!("--shard `{spec}`: expected I/K (for example 0/4) or env");
        };
        [number("shard index", i)?, number("shard count", k)?]
    };
    if k == 0 || i >= k {
        bail!(
            "--shard {i}/{k}: the index must be below the count (0 to {})",
            k.max(1) - 1
        );
    }
    Ok([i, k])
}
