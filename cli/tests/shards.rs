//! `radar-ism label` at dataset scale, as separate processes: three shards cover every scan
//! exactly once and, merged, equal a single run byte for byte; a run killed midway and started
//! again finishes with the same outputs and redoes no finished scan.

mod common;

use common::root;
use radar_ism::datasets::{DatasetKind, export};
use radar_ism::sim::{Dataset, SimConfig, Split};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("radar-ism-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A simulated Boreas drive of `frames` scans.
fn drive(dir: &Path, frames: usize) -> PathBuf {
    let base = SimConfig::default();
    let ds = Dataset::new(export::config_for(DatasetKind::Boreas, &base), Split::Test, 5).unwrap();
    export::export(DatasetKind::Boreas, &ds, 0..frames, &dir.join("raw"), &|| {}).unwrap()[0]
        .folder
        .clone()
}

fn label(src: &Path, out: &Path, shard: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_radar-ism"));
    c.args(["label", "--dataset", "boreas"]).arg(src).arg("--out").arg(out);
    c.args(["--shard", shard]).env("RAYON_NUM_THREADS", "1");
    c
}

/// The names of the files that differ between two folders' contents (an empty list: equal).
fn differing(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>) -> Vec<String> {
    let names: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    names.into_iter().filter(|n| a.get(*n) != b.get(*n)).cloned().collect()
}

/// Every file under `dir` by its path there (`STEM/p.npy` for a scan's folder), with its bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for p in std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().path()) {
            if p.is_dir() {
                todo.push(p);
            } else {
                let name = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(name, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// The finished scans' entries in `dir`, by name only: a running job renames files meanwhile.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".entry.json"))
        .collect();
    names.sort();
    names
}

#[test]
fn three_shards_cover_every_scan_once_and_merge_to_a_single_run() {
    let dir = scratch("shards");
    let src = drive(&dir, 9);
    let single = dir.join("single");
    assert!(label(&src, &single, "1/1").status().unwrap().success());
    let sharded = dir.join("sharded");
    let mut per_shard = Vec::new();
    for k in 1..=3 {
        let out = label(&src, &sharded, &format!("{k}/3")).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let manifest: serde_json::Value = serde_json::from_slice(
            &std::fs::read(sharded.join(format!("manifest.shard-{k}-of-3.json"))).unwrap(),
        )
        .unwrap();
        per_shard.push(manifest["frames"].as_array().unwrap().len());
    }
    assert_eq!(per_shard.iter().sum::<usize>(), 9, "each scan once: {per_shard:?}");
    assert!(per_shard.iter().all(|&n| n < 9), "the shards split the job: {per_shard:?}");
    assert!(!sharded.join("manifest.json").exists());
    let merge =
        Command::new(env!("CARGO_BIN_EXE_radar-ism")).arg("merge").arg(&sharded).output().unwrap();
    assert!(merge.status.success(), "{}", String::from_utf8_lossy(&merge.stderr));
    let mut merged = files(&sharded);
    merged.retain(|name, _| !name.starts_with("manifest.shard-"));
    assert_eq!(differing(&merged, &files(&single)), Vec::<String>::new(), "merged shards differ");
    // A missing shard is refused.
    std::fs::remove_file(sharded.join("manifest.shard-2-of-3.json")).unwrap();
    let merge =
        Command::new(env!("CARGO_BIN_EXE_radar-ism")).arg("merge").arg(&sharded).output().unwrap();
    assert_eq!(merge.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&merge.stderr).contains("shards 1 to 3"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_run_restarts_where_it_stopped() {
    let dir = scratch("killed");
    let frames = 16;
    let src = drive(&dir, frames);
    let reference = dir.join("reference");
    assert!(label(&src, &reference, "1/1").status().unwrap().success());
    let out = dir.join("out");
    let mut child = label(&src, &out, "1/1").spawn().unwrap();
    let start = std::time::Instant::now();
    while (!out.exists() || entries(&out).len() < 3) && start.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let finished = entries(&out);
    assert!(
        finished.len() >= 3 && finished.len() < frames,
        "killed with {} of {frames} scans finished: not midway",
        finished.len()
    );
    assert!(!out.join("manifest.json").exists(), "the manifest is written last");
    let before: BTreeMap<String, std::time::SystemTime> = finished
        .iter()
        .map(|n| (n.clone(), std::fs::metadata(out.join(n)).unwrap().modified().unwrap()))
        .collect();
    let rerun = label(&src, &out, "1/1").output().unwrap();
    assert!(rerun.status.success());
    let said = String::from_utf8_lossy(&rerun.stderr);
    assert!(said.contains(&format!("({} already done)", finished.len())), "{said}");
    for (name, time) in &before {
        assert_eq!(
            std::fs::metadata(out.join(name)).unwrap().modified().unwrap(),
            *time,
            "{name} redone"
        );
    }
    let mut got = files(&out);
    got.retain(|name, _| !name.ends_with(".tmp"));
    assert_eq!(differing(&got, &files(&reference)), Vec::<String>::new(), "the rerun differs");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn infer_shards_from_a_list_and_an_array_jobs_index_merge_to_a_single_run() {
    let dir = scratch("infer-shards");
    let samples = root().join("www/samples/oxford-radar-robotcar");
    let mut scans: Vec<String> = std::fs::read_dir(&samples)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    scans.sort();
    scans.truncate(5);
    // A list of paths relative to the list's folder, as a job's input list would be.
    let list = samples.join(format!("list-{}.txt", std::process::id()));
    std::fs::write(&list, scans.join("\n")).unwrap();
    // `env`: the shard comes from the array job's index, as the Kubernetes Indexed Job and the
    // Slurm array of deploy/ run it.
    let infer = |out: &Path, shard: &[&str], index: Option<(&str, &str)>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_radar-ism"));
        c.arg("infer").arg(&list).arg("--out").arg(out).args(shard);
        c.env_remove("JOB_COMPLETION_INDEX").env_remove("SLURM_ARRAY_TASK_ID");
        if let Some((k, v)) = index {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let single = dir.join("single");
    infer(&single, &["--shard", "1/1"], None);
    let sharded = dir.join("sharded");
    let env = ["--shard", "env", "--shards", "3"];
    infer(&sharded, &env, Some(("JOB_COMPLETION_INDEX", "0")));
    infer(&sharded, &env, Some(("SLURM_ARRAY_TASK_ID", "1")));
    infer(&sharded, &["--shard", "3/3"], None);
    let merge =
        Command::new(env!("CARGO_BIN_EXE_radar-ism")).arg("merge").arg(&sharded).output().unwrap();
    std::fs::remove_file(&list).ok();
    assert!(merge.status.success(), "{}", String::from_utf8_lossy(&merge.stderr));
    let mut merged = files(&sharded);
    merged.retain(|name, _| !name.starts_with("summary.shard-"));
    let reference = files(&single);
    assert_eq!(differing(&merged, &reference), Vec::<String>::new(), "merged shards differ");
    let summary: serde_json::Value = serde_json::from_slice(&reference["summary.json"]).unwrap();
    assert_eq!(summary["scans"].as_array().unwrap().len(), 5);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_resumed_infer_redoes_what_another_model_made_and_twin_names_are_refused() {
    let dir = scratch("infer-resume");
    let samples = root().join("www/samples/oxford-radar-robotcar");
    let mut scans: Vec<PathBuf> = std::fs::read_dir(&samples)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    scans.sort();
    scans.truncate(2);
    let out = dir.join("out");
    let infer = |model: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
            .arg("infer")
            .args(&scans)
            .arg("--out")
            .arg(&out)
            .args(["--model", model])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    infer("deep-ism");
    let said = infer("deep-ism");
    assert!(said.contains("(2 already done,"), "{said}");
    let said = infer("deep-ism:fast-v1");
    assert!(said.contains("(0 already done,"), "another model's maps were kept: {said}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for entry in summary["scans"].as_array().unwrap() {
        assert_eq!(entry["model"], summary["model"], "{entry}");
    }
    // A scan replaced under its name, or a map deleted or cut short, is inferred again.
    let changed = dir.join("changed");
    std::fs::create_dir_all(&changed).unwrap();
    let scan = changed.join("a.png");
    let infer_one = || {
        let o = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
            .args(["infer", scan.to_str().unwrap(), "--out", dir.join("out2").to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    std::fs::copy(&scans[0], &scan).unwrap();
    infer_one();
    assert!(infer_one().contains("(1 already done,"));
    std::fs::copy(&scans[1], &scan).unwrap();
    let said = infer_one();
    assert!(said.contains("(0 already done,"), "the old scan's maps were kept: {said}");
    let p_npy = dir.join("out2/a/p.npy");
    let bytes = std::fs::read(&p_npy).unwrap();
    std::fs::write(&p_npy, &bytes[..bytes.len() / 2]).unwrap();
    let said = infer_one();
    assert!(said.contains("(0 already done,"), "a truncated map was kept: {said}");
    assert_eq!(std::fs::read(&p_npy).unwrap(), bytes);
    std::fs::remove_file(dir.join("out2/a/uncertainty.png")).unwrap();
    assert!(infer_one().contains("(0 already done,"), "a deleted picture was not made again");
    // The same file name from two folders would write the same outputs.
    let twin = dir.join("twin");
    std::fs::create_dir_all(&twin).unwrap();
    std::fs::copy(&scans[0], twin.join(scans[0].file_name().unwrap())).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
        .arg("infer")
        .arg(&scans[0])
        .arg(twin.join(scans[0].file_name().unwrap()))
        .arg("--out")
        .arg(dir.join("twins"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("distinct stems"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
