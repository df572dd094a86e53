//! Jobs split over machines with no coordinator: `--shard K/N` takes the inputs whose file
//! name hashes to `K - 1` modulo `N` (SHA-256 of the name, so every machine agrees whatever
//! its file system lists first), each shard writes its own summary
//! (`NAME.shard-K-of-N.json`), and [`merge`] joins the summaries into the one a single run
//! writes, byte for byte. Outputs are written atomically and the summary entry of an input
//! last, so a restarted shard skips what is finished (see [`crate::datasets::label_drive`]).

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// One shard of a job: `index` of `count`, 1-based as users write it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, 1 to `count`.
    pub index: u32,
    /// How many shards share the job.
    pub count: u32,
}

impl Shard {
    /// The whole job.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether the input named `name` is this shard's.
    pub fn owns(&self, name: &str) -> bool {
        use sha2::Digest;
        let digest = sha2::Sha256::digest(name.as_bytes());
        let h = u64::from_le_bytes(digest[..8].try_into().expect("8 bytes"));
        h % self.count as u64 == (self.index - 1) as u64
    }

    /// The summary file of this shard for `name` (`manifest.json` ->
    /// `manifest.shard-2-of-3.json`; the whole job keeps `name`).
    pub fn summary_name(&self, name: &str) -> String {
        if self.count == 1 {
            return name.to_string();
        }
        let (stem, ext) = name.rsplit_once('.').unwrap_or((name, "json"));
        format!("{stem}.shard-{}-of-{}.{ext}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || Error::param("shard", "K/N with 1 <= K <= N <= 100000, e.g. 2/8", s);
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) =
            (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if index == 0 || index > count || count > 100_000 {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Shard `K` (1-based) of `N` from the environment of a cluster's array job: Kubernetes
/// Indexed Jobs' `JOB_COMPLETION_INDEX` or Slurm's `SLURM_ARRAY_TASK_ID` (both 0-based here:
/// start Slurm arrays at 0), with `N` given.
pub fn from_environment(count: u32) -> Result<Shard> {
    let index = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"]
        .iter()
        .find_map(|k| std::env::var(k).ok())
        .ok_or_else(|| {
            Error::param("shard", "JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID set", "neither")
        })?;
    let i: u32 = index
        .trim()
        .parse()
        .map_err(|_| Error::param("array index", "a non-negative integer", &index))?;
    format!("{}/{count}", i + 1).parse()
}

/// Joins the shard summaries `NAME.shard-K-of-N.json` in `dir` (all `N` of them, each once)
/// into `NAME.json`: their fields must agree but for the list `list`, whose entries are joined
/// and sorted by `key`, as a single run orders them. Returns the merged file's path.
pub fn merge(dir: &Path, name: &str, list: &str, key: &str) -> Result<PathBuf> {
    let (stem, ext) = name.rsplit_once('.').unwrap_or((name, "json"));
    let prefix = format!("{stem}.shard-");
    let mut found: Vec<(Shard, PathBuf)> = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir.display(), e))?;
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir.display(), e))?.path();
        let Some(file) = path.file_name().and_then(|f| f.to_str()) else { continue };
        let Some(rest) =
            file.strip_prefix(&prefix).and_then(|r| r.strip_suffix(&format!(".{ext}")))
        else {
            continue;
        };
        let shard: Shard = rest
            .replacen("-of-", "/", 1)
            .parse()
            .map_err(|_| Error::data(format!("{}: not a shard summary's name", path.display())))?;
        found.push((shard, path));
    }
    if found.is_empty() {
        return Err(Error::data(format!(
            "{}: no {prefix}K-of-N.{ext} files to merge",
            dir.display()
        )));
    }
    found.sort_by_key(|(s, _)| (s.count, s.index));
    let count = found[0].0.count;
    let indices: Vec<u32> = found.iter().map(|(s, _)| s.index).collect();
    if found.iter().any(|(s, _)| s.count != count) || indices != (1..=count).collect::<Vec<_>>() {
        return Err(Error::data(format!(
            "{}: expected shards 1 to {count} of {count} once each, found {:?}",
            dir.display(),
            found.iter().map(|(s, _)| s.to_string()).collect::<Vec<_>>()
        )));
    }
    let mut merged: Option<serde_json::Map<String, serde_json::Value>> = None;
    let mut items: Vec<serde_json::Value> = Vec::new();
    for (_, path) in &found {
        let v: serde_json::Value = serde_json::from_slice(&crate::error::read_file(path)?)
            .map_err(|e| Error::data(format!("{}: not JSON: {e}", path.display())))?;
        let serde_json::Value::Object(mut fields) = v else {
            return Err(Error::data(format!("{}: expected a JSON object", path.display())));
        };
        let Some(serde_json::Value::Array(list_items)) = fields.remove(list) else {
            return Err(Error::data(format!("{}: no {list:?} array", path.display())));
        };
        items.extend(list_items);
        fields.remove("count");
        match &merged {
            None => merged = Some(fields),
            Some(first) if *first != fields => {
                return Err(Error::data(format!(
                    "{}: its fields differ from shard 1's: not the same job",
                    path.display()
                )));
            }
            Some(_) => {}
        }
    }
    sort_entries(&mut items, key);
    // Shards split the items once each: an item twice means a shard's file was copied or a
    // run was merged into another.
    if let Some(w) =
        items.windows(2).find(|w| w[0].get(key).is_some() && w[0].get(key) == w[1].get(key))
    {
        return Err(Error::data(format!(
            "{}: {key} {} is in more than one shard: not shards of one job",
            dir.display(),
            w[0][key]
        )));
    }
    let mut out = merged.expect("at least one shard");
    out.insert("count".into(), items.len().into());
    out.insert(list.into(), items.into());
    let path = dir.join(name);
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(out)).expect("json");
    crate::files::write_atomic(&path, text.as_bytes())?;
    Ok(path)
}

pub use crate::batch::sort_entries;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_names_exactly_once() {
        let names: Vec<String> =
            (0..500).map(|k| format!("{}.png", 1_600_000_000_000_000u64 + k * 250_000)).collect();
        let shards: Vec<Shard> = (1..=3).map(|k| format!("{k}/3").parse().unwrap()).collect();
        for n in &names {
            assert_eq!(shards.iter().filter(|s| s.owns(n)).count(), 1, "{n}");
        }
        let sizes: Vec<usize> =
            shards.iter().map(|s| names.iter().filter(|n| s.owns(n)).count()).collect();
        assert!(sizes.iter().all(|&c| c > 120), "{sizes:?}");
        assert!(Shard::ALL.owns("anything"));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", "1/200000"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        assert_eq!(shards[1].summary_name("manifest.json"), "manifest.shard-2-of-3.json");
        assert_eq!(Shard::ALL.summary_name("manifest.json"), "manifest.json");
    }

    #[test]
    fn an_item_in_two_shards_is_refused_on_merge() {
        let dir = std::env::temp_dir().join(format!("radar-ism-merge-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let shard = |k: u32, scans: &[&str]| {
            let items: Vec<_> = scans.iter().map(|s| serde_json::json!({ "scan": s })).collect();
            let v = serde_json::json!({ "model": "m", "count": items.len(), "scans": items });
            std::fs::write(dir.join(format!("summary.shard-{k}-of-2.json")), v.to_string())
                .unwrap();
        };
        shard(1, &["a.png", "b.png"]);
        shard(2, &["a.png", "b.png"]); // shard 1's file copied over shard 2's
        let e = merge(&dir, "summary.json", "scans", "scan").unwrap_err().to_string();
        assert!(e.contains("\"a.png\" is in more than one shard"), "{e}");
        shard(2, &["c.png"]);
        let merged = merge(&dir, "summary.json", "scans", "scan").unwrap();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(merged).unwrap()).unwrap();
        assert_eq!(v["count"], 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
