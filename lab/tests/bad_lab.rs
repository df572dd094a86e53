//! The lab's commands against careless use (issue 16), as `cli/tests/bad_cli.rs` tries the
//! user's: bad options are errors that name the option and exit non-zero (never a panic, never
//! a silent success), and a report to a full disk or a closed pipe is no panic.

#[path = "../../cli/tests/common/mod.rs"]
mod common;

use common::{root, stderr};
use std::path::Path;
use std::process::{Command, Output};

fn radar_ism_lab(args: &[&str], cwd: &Path) -> Output {
    common::run(env!("CARGO_BIN_EXE_radar-ism-lab"), args, cwd)
}

fn fails_with(args: &[&str], needle: &str) {
    common::fails_with(env!("CARGO_BIN_EXE_radar-ism-lab"), args, needle)
}

fn tempdir(name: &str) -> std::path::PathBuf {
    common::tempdir("bad-lab", name)
}

#[test]
fn the_plan_command_prints_the_structure_the_model_walks() {
    let root = root();
    let o = radar_ism_lab(&["plan", "www/models/fast.json"], root);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let want = radar_ism::model::IsmConfig::fast().flops_per_frame().unwrap();
    assert_eq!(plan["flops"].as_u64(), Some(want));
    assert_eq!(plan["encoder"].as_array().map(Vec::len), Some(4));
    fails_with(&["plan", "no-such-model.json"], "no-such-model.json");
}

#[test]
fn map_eval_scores_every_map_of_a_short_drive_and_refuses_an_empty_run() {
    let root = root();
    let out = tempdir("map-eval");
    let o = out.to_str().unwrap();
    fails_with(&["map-eval", "--drives", "0", "--out", o], "drives");
    fails_with(&["map-eval", "--frames", "0", "--out", o], "frames");
    fails_with(&["map-eval", "--frames", "41", "--out", o], "1 to 40");
    fails_with(&["map-eval", "--free-margin", "0.6", "--out", o], "--hit-p");
    fails_with(&["map-eval", "--pose-noise", "0.01,1,0.2", "--out", o], "four numbers");
    let args = ["map-eval", "--drives", "1", "--frames", "3", "--tune-drives", "1"];
    let r = radar_ism_lab(
        &[&args[..], &["--model", "deep-ism", "--gamma-max", "0.8", "--hit-p", "0.65"]]
            .concat()
            .into_iter()
            .chain(["--free-margin", "0.6", "--unclamped", "--resamples", "50", "--out", o])
            .chain(["--pose-noise", "0.01,1,0.2,0.5"])
            .collect::<Vec<_>>(),
        root,
    );
    assert!(r.status.success(), "{}", stderr(&r));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("map-eval.json")).unwrap()).unwrap();
    let maps = json["maps"].as_array().unwrap();
    let names: Vec<&str> = maps.iter().map(|m| m["map"].as_str().unwrap()).collect();
    for want in [
        "lidar labels",
        "CFAR beam ISM",
        "deep-ism",
        "deep-ism, log-odds unclamped",
        "deep-ism, poses with 1 % drift, 1 deg / 100 m, jitter 0.2 m / 0.5 deg",
        "deep-ism, hits win above p 0.65, no free within 0.6 m of a hit, gamma <= 0.8",
    ] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    for m in maps {
        let s = &m["scores"];
        for k in ["occupied_iou", "free_iou", "wrongly_free", "unknown", "ece", "ghosts"] {
            let v = s[k].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&v), "{}: {k} = {v}", m["map"]);
        }
        assert!(s["cells"].as_u64().unwrap() > 10_000, "{}", m["map"]);
        // A 95 % interval over drives holds each score; with one drive it is the score.
        for k in ["occupied_iou", "free_iou", "wrongly_free"] {
            let i = m["intervals_95"][k].as_array().unwrap();
            let (lo, hi) = (i[0].as_f64().unwrap(), i[1].as_f64().unwrap());
            assert!(lo <= s[k].as_f64().unwrap() + 1e-12 && s[k].as_f64().unwrap() <= hi + 1e-12);
        }
        let deep = m["map"].as_str().unwrap().starts_with("deep-ism");
        assert_eq!(m["minus_cfar_intervals_95"].is_object(), deep, "{}", m["map"]);
        let b = &m["scores_in_label_band"];
        assert_eq!(b["cells"], s["cells"], "the same cells against either truth");
        assert!(b["wrongly_free"].as_f64().unwrap() <= 1.0);
    }
    let md = std::fs::read_to_string(out.join("map-eval.md")).unwrap();
    // Three tables: against the truth, each deep map against the CFAR map, and against the
    // objects in the labels' band.
    let deep_maps = names.iter().filter(|n| n.starts_with("deep-ism")).count();
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| map")).count(),
        2 * maps.len() + deep_maps
    );
    assert!(out.join("drive0.png").is_file() && out.join("beam-model.json").is_file());
    assert!(out.join("drive0_errors.png").is_file());
    assert!(md.contains("driveK_errors.png` = \"CFAR beam ISM\", then \"deep-ism, hits win above p 0.65, gamma <= 0.8\""), "{md}");
}

#[test]
fn robustness_scores_every_nuisance_and_refuses_an_empty_run() {
    let out = tempdir("robustness");
    let o = out.to_str().unwrap();
    fails_with(&["robustness", "--count", "0", "--out", o], "count");
    assert!(!out.join("robustness.md").exists(), "a refused run writes nothing");
    let r = radar_ism_lab(&["robustness", "--count", "2", "--out", o], root());
    assert!(r.status.success(), "{}", stderr(&r));
    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("robustness.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    let cases: Vec<&str> = rows.iter().map(|r| r["result"]["case"].as_str().unwrap()).collect();
    assert_eq!(cases.len(), 6, "{cases:?}");
    assert_eq!(cases[0], "none");
    let value = |case: &str, what: &str| {
        rows.iter().find(|r| r["result"]["case"] == case).unwrap()["result"][what].as_f64().unwrap()
    };
    for case in &cases {
        let iou = value(case, "occupied_iou");
        assert!(iou > 0.0 && iou < 1.0, "{case}: {iou}");
    }
    // A nuisance is applied: the scan the model reads is not the clean one.
    assert_ne!(value("none", "occupied_gamma"), value("range tail -22 dB", "occupied_gamma"));
    assert!(
        std::fs::read_to_string(out.join("robustness.md"))
            .unwrap()
            .contains("| deep-ism | all three |")
    );
}

#[test]
fn counts_lists_and_model_ids_out_of_range_are_refused_before_any_work() {
    let dir = tempdir("limits");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let real = root().join("www/samples/oxford-radar-robotcar");
    let r = real.to_str().unwrap();
    // Each of these held every frame in memory until it ran out (1.2-1.9 GB a minute).
    fails_with(&["tune-baselines", "--count", "100000000", "--out", o], "1 to 10000");
    fails_with(&["tune-baselines", "--count", "0", "--out", o], "1 to 10000");
    fails_with(&["robustness", "--count", "100000000", "--out", o], "1 to 10000");
    fails_with(&["real-eval", "--real", r, "--sim-count", "100000000", "--out", o], "0 to 10000");
    fails_with(
        &["real-eval", "--real", r, "--models", ",,", "--sim-count", "0", "--out", o],
        "at least one model id",
    );
    fails_with(
        &["map-eval", "--drives", "0", "--out", o],
        "invalid drives: expected 1 to 1000, got 0",
    );
    // A model id is deep-ism[:NAME]: anything else once became part of an output's file name.
    fails_with(
        &["real-eval", "--real", r, "--models", "../../escaped", "--sim-count", "0", "--out", o],
        "expected deep-ism or deep-ism:NAME",
    );
    assert!(!dir.join("escaped_1547131046353776.png").exists());
}

#[test]
fn a_run_before_its_first_validation_plots_its_loss_and_probit_reads_a_negative_gamma() {
    let dir = tempdir("early-run");
    let csv = dir.join("metrics.csv");
    std::fs::write(&csv, "frames_seen,loss,val_occupied_iou\n4,2.5,NaN\n8,2.1,NaN\n12,1.9,NaN\n")
        .unwrap();
    let png = dir.join("curves.png");
    let o = radar_ism_lab(
        &["plot-training", csv.to_str().unwrap(), "--out", png.to_str().unwrap()],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // A negative value is the parameter's fault, not an unknown flag.
    fails_with(
        &["probit", "--mu", "0", "--gamma", "-1"],
        "expected a finite standard deviation >= 0, got -1",
    );
}

#[test]
fn a_report_to_a_full_disk_or_a_closed_pipe_is_no_panic() {
    let dir = tempdir("stdout");
    let plan = root().join("www/models/fast.json");
    let plan = plan.to_str().unwrap();
    if let Ok(full) = std::fs::File::create("/dev/full") {
        let o = Command::new(env!("CARGO_BIN_EXE_radar-ism-lab"))
            .args(["plan", plan])
            .stdout(full)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(74), "{err}");
        assert!(err.contains("standard output") && !err.contains("panicked"), "{err}");
    }
    // A reader that has gone (`| head -1`): the report is dropped, the command succeeds.
    let mut child = Command::new(env!("CARGO_BIN_EXE_radar-ism-lab"))
        .args(["probit", "--mu", "1", "--gamma", "1"])
        .current_dir(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success() && !stderr(&o).contains("panicked"), "{}", stderr(&o));
}

#[test]
fn real_eval_reads_scans_as_infer_does_and_leaves_out_a_broken_one() {
    let dir = tempdir("real-eval-folder");
    let samples = root().join("www/samples/oxford-radar-robotcar");
    let real = dir.join("real");
    std::fs::create_dir_all(&real).unwrap();
    let scan = std::fs::read(samples.join("1547131046353776.png")).unwrap();
    std::fs::write(real.join("1547131046353776.png"), &scan).unwrap();
    std::fs::write(real.join("1547131046353776.fig2.png"), &scan).unwrap(); // not a scan
    std::fs::write(real.join("broken.png"), &scan[..3000]).unwrap();
    // The output goes into a folder that is not there yet.
    let out = dir.join("new").join("out");
    let o = radar_ism_lab(
        &["real-eval", "--real", real.to_str().unwrap(), "--out", out.to_str().unwrap()],
        &dir,
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("left out") && err.contains("broken.png"), "{err}");
    let md = std::fs::read_to_string(out.join("real-eval.md")).unwrap();
    assert!(md.contains("on 1 real scans"), "{md}");
    assert!(!md.contains("NaN"), "an empty zone printed NaN:\n{md}");
}
