//! The batch layout both command lines write (GUIDE.md, "The batch contract"): on the same
//! scans the same folders and file names, resumed by `infer.json`. `tests/node/cli.test.mjs`
//! asserts the same of `node www/cli.mjs infer` on these scans.

mod common;

use common::{root, run, stderr};
use std::path::Path;

/// A scan's folder, as both CLIs write it (sorted).
const LAYOUT: [&str; 6] =
    ["gamma.npy", "infer.json", "occupancy.png", "p.npy", "segmentation.png", "uncertainty.png"];

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn infer_writes_a_folder_per_scan_with_the_node_clis_names_and_resumes() {
    let dir = std::env::temp_dir().join(format!("radar-ism-layout-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scans = dir.join("scans");
    std::fs::create_dir_all(&scans).unwrap();
    let sample = root().join("www/samples/oxford-radar-robotcar");
    for n in ["1547131046353776.png", "1547131046606586.png"] {
        std::fs::copy(sample.join(n), scans.join(n)).unwrap();
    }
    // Not scans by the rule both CLIs take from the library.
    std::fs::copy(sample.join("1547131046353776.png"), scans.join("1547131046353776.native.png"))
        .unwrap();
    std::fs::write(scans.join(".hidden.png"), b"x").unwrap();
    std::fs::write(scans.join("notes.txt"), b"x").unwrap();
    let out = dir.join("out");
    let bin = env!("CARGO_BIN_EXE_radar-ism");
    let infer =
        || run(bin, &["infer", scans.to_str().unwrap(), "--out", out.to_str().unwrap()], &dir);
    let o = infer();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(&out), ["1547131046353776", "1547131046606586", "summary.json"]);
    for stem in ["1547131046353776", "1547131046606586"] {
        assert_eq!(names(&out.join(stem)), LAYOUT, "{stem}");
    }
    // The summary the Node CLI writes too (`radar_ism::batch::summary`): the model's id and
    // each scan's infer.json, by scan.
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let summary = read(&out.join("summary.json"));
    assert_eq!(summary["model"], "deep-ism");
    assert_eq!(summary["count"], 2);
    for (k, stem) in ["1547131046353776", "1547131046606586"].iter().enumerate() {
        assert_eq!(summary["scans"][k], read(&out.join(stem).join("infer.json")), "{stem}");
    }
    let said = stderr(&infer());
    assert!(said.contains("(2 already done,"), "{said}");
    std::fs::remove_dir_all(&dir).ok();
}
