//! Which share of the runs this process flies: `--shard I/N`, or the array
//! index of the scheduler it runs under. A pure function of the flags and
//! an environment map ([`resolve`]), so each source is tested alone.
//!
//! | scheduler | index | count |
//! |---|---|---|
//! | Slurm job array | `(SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP` | `SLURM_ARRAY_TASK_COUNT` |
//! | Kubernetes Indexed Job | `JOB_COMPLETION_INDEX` | `--shards N` (the Job's `completions`) |
//! | HyperQueue task array | `HQ_TASK_ID` | `--shards N` |
//! | AWS Batch array job | `AWS_BATCH_JOB_ARRAY_INDEX` | `AWS_BATCH_JOB_ARRAY_SIZE`, else `--shards N` |
//!
//! `--shard` wins over every variable; with none of them the sweep is not
//! sharded (`0/1`).

use std::collections::HashMap;

/// Where the shard came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// `--shard I/N`.
    Flag,
    /// A Slurm job array.
    Slurm,
    /// A Kubernetes Indexed Job.
    Kubernetes,
    /// A HyperQueue task array.
    HyperQueue,
    /// An AWS Batch array job.
    AwsBatch,
    /// Not sharded.
    None,
}

impl Source {
    /// The source as the sweep's first line names it.
    pub fn describe(self) -> &'static str {
        match self {
            Source::Flag => "--shard",
            Source::Slurm => "Slurm (SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT)",
            Source::Kubernetes => "Kubernetes Indexed Job (JOB_COMPLETION_INDEX, --shards)",
            Source::HyperQueue => "HyperQueue (HQ_TASK_ID, --shards)",
            Source::AwsBatch => "AWS Batch (AWS_BATCH_JOB_ARRAY_INDEX)",
            Source::None => "no scheduler variable: not sharded",
        }
    }
}

/// Runs with `run % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard's index, from 0.
    pub index: u64,
    /// The number of shards.
    pub count: u64,
    /// Where `index` and `count` came from.
    pub source: Source,
}

impl Shard {
    /// The whole sweep, not sharded.
    pub const WHOLE: Shard = Shard {
        index: 0,
        count: 1,
        source: Source::None,
    };

    /// Whether this shard flies run `run`.
    pub fn owns(&self, run: u64) -> bool {
        run % self.count == self.index
    }
}

/// Why the shard was refused (refused input: exit 2). Each message is one
/// line naming the flag or variable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// `--shard` that is not `I/N` with `0 <= I < N`.
    #[error("--shard `{0}`: expected I/N with 0 <= I < N")]
    Flag(String),
    /// `--shards 0`.
    #[error("--shards must be at least 1")]
    ZeroShards,
    /// A scheduler variable that is not a non-negative integer.
    #[error("{name}=`{value}` is not a non-negative integer")]
    Var {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: String,
        /// Why it is not one.
        #[source]
        source: std::num::ParseIntError,
    },
    /// A scheduler gives an index but not the number of shards.
    #[error("{0} is set: give the number of shards with --shards N")]
    NeedShards(&'static str),
    /// A Slurm task id below the array's first.
    #[error("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")]
    SlurmBelowMin,
    /// An array that is not `MIN-MAX:STEP` (e.g. `--array=1,2,7`): its
    /// task ids do not number the shards.
    #[error("SLURM_ARRAY_TASK_ID={id} is not SLURM_ARRAY_TASK_MIN={min} plus a multiple of SLURM_ARRAY_TASK_STEP={step}: use --array=MIN-MAX[:STEP]")]
    SlurmStep {
        /// `SLURM_ARRAY_TASK_ID`.
        id: u64,
        /// `SLURM_ARRAY_TASK_MIN`.
        min: u64,
        /// `SLURM_ARRAY_TASK_STEP`.
        step: u64,
    },
    /// `--shards N` without a scheduler's index.
    #[error(
        "--shards {0} without a scheduler index (SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX, HQ_TASK_ID, AWS_BATCH_JOB_ARRAY_INDEX): use --shard I/N"
    )]
    NoIndex(u64),
    /// `--shards N` and a scheduler's count that differ.
    #[error("--shards {shards} disagrees with the scheduler's count {count}")]
    Disagree {
        /// `--shards`.
        shards: u64,
        /// The scheduler's.
        count: u64,
    },
    /// An index not below the number of shards.
    #[error("{}: index {index} is not below the count {count}", from.describe())]
    OutOfRange {
        /// Where the index came from.
        from: Source,
        /// The index.
        index: u64,
        /// The number of shards.
        count: u64,
    },
}

/// Parse `I/N`.
pub fn parse_flag(s: &str) -> Result<(u64, u64), ShardError> {
    let bad = || ShardError::Flag(s.to_string());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let i: u64 = i.trim().parse().map_err(|_| bad())?;
    let n: u64 = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

fn var(env: &HashMap<String, String>, name: &'static str) -> Result<Option<u64>, ShardError> {
    match env.get(name) {
        None => Ok(None),
        Some(v) => v
            .trim()
            .parse()
            .map(Some)
            .map_err(|source| ShardError::Var {
                name,
                value: v.clone(),
                source,
            }),
    }
}

/// The shard from `--shard` (`flag`), `--shards` (`shards`) and the
/// environment `env`. Errors are one line naming the variable or flag.
pub fn resolve(
    flag: Option<&str>,
    shards: Option<u64>,
    env: &HashMap<String, String>,
) -> Result<Shard, ShardError> {
    if let Some(f) = flag {
        let (index, count) = parse_flag(f)?;
        return Ok(Shard {
            index,
            count,
            source: Source::Flag,
        });
    }
    if shards == Some(0) {
        return Err(ShardError::ZeroShards);
    }
    let need = ShardError::NeedShards;
    let (index, count, source) = if let Some(id) = var(env, "SLURM_ARRAY_TASK_ID")? {
        let min = var(env, "SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = var(env, "SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let count = var(env, "SLURM_ARRAY_TASK_COUNT")?.or(shards);
        let off = id.checked_sub(min).ok_or(ShardError::SlurmBelowMin)?;
        if off % step != 0 {
            return Err(ShardError::SlurmStep { id, min, step });
        }
        let idx = off / step;
        (
            idx,
            count.ok_or(need("SLURM_ARRAY_TASK_ID"))?,
            Source::Slurm,
        )
    } else if let Some(i) = var(env, "JOB_COMPLETION_INDEX")? {
        (
            i,
            shards.ok_or(need("JOB_COMPLETION_INDEX"))?,
            Source::Kubernetes,
        )
    } else if let Some(i) = var(env, "HQ_TASK_ID")? {
        (i, shards.ok_or(need("HQ_TASK_ID"))?, Source::HyperQueue)
    } else if let Some(i) = var(env, "AWS_BATCH_JOB_ARRAY_INDEX")? {
        let count = var(env, "AWS_BATCH_JOB_ARRAY_SIZE")?.or(shards);
        (
            i,
            count.ok_or(need("AWS_BATCH_JOB_ARRAY_INDEX"))?,
            Source::AwsBatch,
        )
    } else if let Some(n) = shards {
        return Err(ShardError::NoIndex(n));
    } else {
        return Ok(Shard::WHOLE);
    };
    if let Some(n) = shards {
        if n != count {
            return Err(ShardError::Disagree { shards: n, count });
        }
    }
    if count == 0 || index >= count {
        return Err(ShardError::OutOfRange {
            from: source,
            index,
            count,
        });
    }
    Ok(Shard {
        index,
        count,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(kv: &[(&str, &str)]) -> HashMap<String, String> {
        kv.iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    fn shard(index: u64, count: u64, source: Source) -> Shard {
        Shard {
            index,
            count,
            source,
        }
    }

    #[test]
    fn each_scheduler_picks_its_shard() {
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]);
        assert_eq!(resolve(None, None, &slurm), Ok(shard(3, 5, Source::Slurm)));
        // --array=0-4:2: tasks 0, 2, 4 are shards 0, 1, 2 of 3.
        for (id, index) in [("0", 0), ("2", 1), ("4", 2)] {
            let stepped = env(&[
                ("SLURM_ARRAY_TASK_ID", id),
                ("SLURM_ARRAY_TASK_MIN", "0"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
            ]);
            assert_eq!(
                resolve(None, None, &stepped),
                Ok(shard(index, 3, Source::Slurm))
            );
        }
        let list = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert_eq!(
            resolve(None, None, &list),
            Err(ShardError::SlurmStep {
                id: 3,
                min: 0,
                step: 2
            })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "2")]);
        assert_eq!(
            resolve(None, Some(4), &k8s),
            Ok(shard(2, 4, Source::Kubernetes))
        );
        let e = resolve(None, None, &k8s).expect_err("needs --shards");
        assert_eq!(e, ShardError::NeedShards("JOB_COMPLETION_INDEX"));
        assert_eq!(
            e.to_string(),
            "JOB_COMPLETION_INDEX is set: give the number of shards with --shards N"
        );
        let hq = env(&[("HQ_TASK_ID", "0")]);
        assert_eq!(
            resolve(None, Some(3), &hq),
            Ok(shard(0, 3, Source::HyperQueue))
        );
        let aws = env(&[
            ("AWS_BATCH_JOB_ARRAY_INDEX", "9"),
            ("AWS_BATCH_JOB_ARRAY_SIZE", "10"),
        ]);
        assert_eq!(
            resolve(None, None, &aws),
            Ok(shard(9, 10, Source::AwsBatch))
        );
        assert_eq!(resolve(None, None, &env(&[])), Ok(Shard::WHOLE));
    }

    #[test]
    fn the_flag_wins_and_nonsense_is_refused() {
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        assert_eq!(
            resolve(Some("3/4"), None, &slurm),
            Ok(shard(3, 4, Source::Flag))
        );
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert_eq!(
                resolve(Some(bad), None, &slurm),
                Err(ShardError::Flag(bad.to_string()))
            );
        }
        assert_eq!(
            resolve(None, Some(3), &slurm),
            Err(ShardError::Disagree {
                shards: 3,
                count: 2
            })
        );
        let over = env(&[("JOB_COMPLETION_INDEX", "4")]);
        let e = resolve(None, Some(4), &over).expect_err("index 4 of 4");
        assert_eq!(
            e.to_string(),
            "Kubernetes Indexed Job (JOB_COMPLETION_INDEX, --shards): index 4 is not below the count 4"
        );
        let e = resolve(None, None, &env(&[("HQ_TASK_ID", "x")])).expect_err("not a number");
        assert_eq!(
            e.to_string(),
            "HQ_TASK_ID=`x` is not a non-negative integer"
        );
        assert!(
            std::error::Error::source(&e).is_some(),
            "keeps the parse error"
        );
    }

    #[test]
    fn shards_partition_the_runs() {
        let owners: Vec<u64> = (0..10)
            .map(|r| {
                (0..4)
                    .filter(|&i| shard(i, 4, Source::Flag).owns(r))
                    .count() as u64
            })
            .collect();
        assert!(owners.iter().all(|&n| n == 1));
    }
}
