//! The native CLI against careless use (issue 16): bad options are errors that name the option
//! and exit non-zero (never a panic, never a silent success), errors about files name the
//! file, and the shipped models are found from any working directory. The lab's commands are
//! `lab/tests/bad_lab.rs`'s.

mod common;

use common::{root, stderr};
use std::path::Path;
use std::process::{Command, Output};

fn radar_ism(args: &[&str], cwd: &Path) -> Output {
    common::run(env!("CARGO_BIN_EXE_radar-ism"), args, cwd)
}

fn fails_with(args: &[&str], needle: &str) {
    common::fails_with(env!("CARGO_BIN_EXE_radar-ism"), args, needle)
}

fn tempdir(name: &str) -> std::path::PathBuf {
    common::tempdir("bad-cli", name)
}

#[test]
fn training_options_out_of_range_are_errors_not_panics_or_empty_models() {
    let out = tempdir("train");
    let o = out.to_str().unwrap();
    fails_with(&["train", "--out", o, "--epoch-frames", "0", "--minutes", "0.01"], "epoch_frames");
    fails_with(&["train", "--out", o, "--minutes", "nan"], "minutes");
    fails_with(&["train", "--out", o, "--minutes=-1"], "minutes");
    fails_with(&["train", "--out", o, "--alpha", "1.5", "--minutes", "0.01"], "alpha");
    fails_with(&["train", "--out", o, "--variant", "huge", "--minutes", "0.01"], "variant");
    assert!(!out.join("model.bpk").exists(), "no model is written by a rejected run");
}

#[test]
fn the_exit_status_says_who_is_at_fault() {
    let dir = tempdir("status");
    let (out, c) = (dir.join("out"), dir.join("c.png"));
    let status = |args: &[&str]| radar_ism(args, &dir).status.code();
    // sysexits(3): a bad argument is a usage error, bad input EX_DATAERR, a failed file EX_IOERR.
    assert_eq!(status(&["train", "--out", out.to_str().unwrap(), "--alpha", "1.5"]), Some(2));
    let junk = dir.join("junk.png");
    std::fs::write(&junk, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    assert_eq!(status(&["cart", junk.to_str().unwrap(), "--out", c.to_str().unwrap()]), Some(65));
    let missing = dir.join("no-such-scan.png");
    assert_eq!(
        status(&["cart", missing.to_str().unwrap(), "--out", c.to_str().unwrap()]),
        Some(74)
    );
}

#[test]
fn a_missing_or_corrupt_file_is_named() {
    let dir = tempdir("files");
    let missing = dir.join("no-such-scan.png");
    let m = missing.to_str().unwrap();
    let out = dir.join("out");
    fails_with(&["infer", m, "--out", out.to_str().unwrap()], "no-such-scan.png");
    fails_with(&["cart", m, "--out", dir.join("c.png").to_str().unwrap()], "no-such-scan.png");
    let junk = dir.join("junk.png");
    std::fs::write(&junk, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    fails_with(&["infer", junk.to_str().unwrap(), "--out", out.to_str().unwrap()], "junk.png");
    fails_with(
        &[
            "infer",
            junk.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--index",
            dir.join("none.json").to_str().unwrap(),
        ],
        "none.json",
    );
    // `--models` is a list of model ids where a command takes one, never the index's path.
    fails_with(
        &[
            "infer",
            junk.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--models",
            dir.join("none.json").to_str().unwrap(),
        ],
        "unexpected argument '--models'",
    );
    fails_with(
        &[
            "infer",
            junk.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--model",
            "deep-ism:nope",
        ],
        "nope",
    );
}

#[test]
fn infer_finds_the_shipped_models_from_any_directory() {
    let dir = tempdir("anywhere");
    let scan = root().join("www/samples/oxford-radar-robotcar/1547131046353776.png");
    let o = radar_ism(&["infer", scan.to_str().unwrap(), "--out", "maps"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("maps").read_dir().unwrap().count() >= 2);
}

#[test]
fn a_weights_file_that_does_not_match_its_digest_is_refused() {
    let dir = tempdir("digest");
    let models = root().join("www/models");
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(models.join("index.json")).unwrap()).unwrap();
    let default = index["default"].as_str().unwrap();
    let v = index["variants"].as_array().unwrap().iter().find(|v| v["name"] == default).unwrap();
    let mut weights = std::fs::read(models.join(v["weights"].as_str().unwrap())).unwrap();
    let mid = weights.len() / 2;
    weights[mid] ^= 1;
    std::fs::write(dir.join("w.bpk"), &weights).unwrap();
    std::fs::copy(models.join(v["config"].as_str().unwrap()), dir.join("c.json")).unwrap();
    let one = serde_json::json!({"default": default, "variants": [{"name": default, "weights": "w.bpk", "config": "c.json", "omega": 1.0, "sha256": v["sha256"]}]});
    std::fs::write(dir.join("index.json"), serde_json::to_vec(&one).unwrap()).unwrap();
    let scan = root().join("www/samples/oxford-radar-robotcar/1547131046353776.png");
    fails_with(
        &[
            "infer",
            scan.to_str().unwrap(),
            "--out",
            dir.join("o").to_str().unwrap(),
            "--index",
            dir.join("index.json").to_str().unwrap(),
        ],
        "sha256",
    );
}

#[test]
fn map_writes_the_ros_pair_of_the_oxford_drive_and_nothing_on_bad_poses() {
    let root = root();
    let sample = root.join("www/samples/oxford-radar-robotcar");
    let out = tempdir("map").join("out");
    let (s, o) = (sample.to_str().unwrap(), out.to_str().unwrap());
    let odometry = sample.join("radar_odometry.csv");
    let r = radar_ism(&["map", s, "--poses", odometry.to_str().unwrap(), "--out", o], root);
    assert!(r.status.success(), "{}", stderr(&r));
    for f in ["map.pgm", "map.yaml", "map.json", "map.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let grid: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("map.json")).unwrap()).unwrap();
    let (w, h) =
        (grid["info"]["width"].as_u64().unwrap(), grid["info"]["height"].as_u64().unwrap());
    assert_eq!(grid["data"].as_array().unwrap().len() as u64, w * h);
    // A bad odometry file is the data's fault (65) and leaves nothing.
    let bad = tempdir("map-bad");
    std::fs::write(bad.join("odometry.csv"), "x,y,yaw\n1,2\n").unwrap();
    let out2 = bad.join("out");
    let r = radar_ism(
        &[
            "map",
            s,
            "--poses",
            bad.join("odometry.csv").to_str().unwrap(),
            "--out",
            out2.to_str().unwrap(),
        ],
        root,
    );
    assert_eq!(r.status.code(), Some(65), "{}", stderr(&r));
    assert!(stderr(&r).contains("odometry.csv"));
    assert!(!out2.exists());
    // Hits win with the gamma cut fuses too; a hit threshold that is no hit is the caller's.
    let o = odometry.to_str().unwrap();
    let hits = bad.join("hits");
    let with = |h: &str, dir: &Path| {
        let d = dir.to_str().unwrap();
        radar_ism(&["map", s, "--poses", o, "--out", d, "--hit-p", h, "--gamma-max", "0.9"], root)
    };
    let r = with("0.65", &hits);
    assert!(r.status.success() && hits.join("map.pgm").is_file(), "{}", stderr(&r));
    let r = with("0.3", &bad.join("no-hits"));
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("hit_p"), "{}", stderr(&r));
    assert!(!bad.join("no-hits").exists());
    // A free margin round hits fuses; without a hit p to keep it round, it is refused.
    let d = bad.join("margin");
    let margin = |extra: &[&str]| {
        let args = ["map", s, "--poses", o, "--out", d.to_str().unwrap(), "--free-margin", "0.6"];
        radar_ism(&[&args[..], extra].concat(), root)
    };
    let r = margin(&["--plain"]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("free_margin_m") && stderr(&r).contains("hit_p"), "{}", stderr(&r));
    assert!(!d.exists());
    let r = margin(&["--plain", "--hit-p", "0.65"]);
    assert!(r.status.success() && d.join("map.json").is_file(), "{}", stderr(&r));
}

#[test]
fn map_fuses_a_simulated_drive_from_its_manifest() {
    let root = root();
    let dir = tempdir("map-manifest");
    let (frames, out) = (dir.join("frames"), dir.join("map"));
    let f = frames.to_str().unwrap();
    let r = radar_ism(&["simulate", "--split", "test", "--count", "3", "--out", f], root);
    assert!(r.status.success(), "{}", stderr(&r));
    let manifest = frames.join("manifest.json");
    let o = out.to_str().unwrap();
    let r = radar_ism(&["map", f, "--poses", manifest.to_str().unwrap(), "--out", o], root);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("fused 3 scans"), "{}", stderr(&r));
    let grid: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("map.json")).unwrap()).unwrap();
    let data = grid["data"].as_array().unwrap();
    assert!(data.iter().any(|v| v.as_i64() == Some(-1)), "cells beyond reach are unknown");
    assert!(
        data.iter().filter(|v| v.as_i64().is_some_and(|p| (0..20).contains(&p))).count() > 1000
    );
    // The map is laid out round the drive's own poses (the manifest's, in the town frame).
    let origin = grid["info"]["origin"]["position"].as_array().unwrap();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&manifest).unwrap()).unwrap();
    let x0 = manifest["frames"][0]["pose"]["x_m"].as_f64().unwrap();
    let width = grid["info"]["width"].as_f64().unwrap() * 0.3;
    let ox = origin[0].as_f64().unwrap();
    assert!(ox < x0 && x0 < ox + width, "the first pose {x0} lies on the map from {ox}");
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.contains("tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn method_lists_and_inputs_that_are_not_files_are_refused_before_any_work() {
    let dir = tempdir("limits");
    fails_with(&["eval", "--methods", ",,,", "--count", "1"], "at least one method id");
    // Inputs that are not regular files are refused unread (a FIFO hung, /dev/zero never ended).
    fails_with(
        &["cart", "/dev/zero", "--out", dir.join("c.png").to_str().unwrap()],
        "a regular file",
    );
    fails_with(
        &["cart", dir.to_str().unwrap(), "--out", dir.join("c.png").to_str().unwrap()],
        "a folder",
    );
}

#[test]
fn a_drive_exported_at_the_models_own_grid_and_a_broken_drive_among_good_ones() {
    let dir = tempdir("export");
    let drives = dir.join("drives");
    // `--navtech` renders on Oxford's own bins: the export once panicked there.
    let o = radar_ism(
        &[
            "simulate",
            "--count",
            "2",
            "--navtech",
            "--export",
            "oxford",
            "--out",
            drives.to_str().unwrap(),
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let good = drives.join("drive-000");
    assert_eq!(std::fs::read_dir(good.join("radar")).unwrap().count(), 2);
    // A copy without its extrinsics is a drive that cannot be read: named, not skipped.
    let broken = drives.join("drive-001");
    std::fs::create_dir_all(broken.join("radar")).unwrap();
    for e in std::fs::read_dir(good.join("radar")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), broken.join("radar").join(e.file_name())).unwrap();
    }
    let labelled = dir.join("labelled");
    fails_with(
        &[
            "label",
            "--dataset",
            "oxford",
            drives.to_str().unwrap(),
            "--out",
            labelled.to_str().unwrap(),
        ],
        "drive-001",
    );
    assert!(!labelled.join("drive-000").exists(), "nothing labelled when a drive is broken");
}

#[test]
fn notes_to_a_closed_pipe_are_no_panic() {
    let dir = tempdir("stdout");
    // Notes to a reader that has gone (`infer ... 2>&1 | head -1`): the batch goes on whole.
    let scans = root().join("www/samples/oxford-radar-robotcar");
    let mut child = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
        .args(["infer", scans.to_str().unwrap(), "--out", "maps"])
        .current_dir(&dir)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    assert!(child.wait().unwrap().success());
    let written = std::fs::read_dir(dir.join("maps")).unwrap().count();
    assert_eq!(written, 11 + 1, "every scan's folder, and the summary");
    let stem = dir.join("maps/1547131046353776");
    assert_eq!(std::fs::read_dir(stem).unwrap().count(), 6, "five maps and the entry");
}

#[test]
fn a_bad_range_resolution_is_the_callers_error_before_any_scan_is_read() {
    let dir = tempdir("range-resolution");
    let missing = dir.join("never-read.png");
    for bad in ["0", "-0.04", "nan", "11", "wide"] {
        let flag = format!("--range-resolution={bad}");
        let out = dir.join("c.png");
        let o = radar_ism(
            &["cart", missing.to_str().unwrap(), "--out", out.to_str().unwrap(), &flag],
            &dir,
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("--range-resolution") && err.contains("(0, 10]"), "{bad}: {err}");
    }
}

#[test]
fn eval_names_the_baselines_file_that_lacks_a_detector() {
    let dir = tempdir("real-eval-folder");
    // A detector the baselines file lacks is named with the file.
    let baselines = dir.join("b.json");
    std::fs::write(
        &baselines,
        r#"{"detectors":[{"method":"cfar-1d-polar","guard":1,"train":8,"pfa":0.001}]}"#,
    )
    .unwrap();
    let b = baselines.to_str().unwrap();
    let methods = "--methods=cfar-1d-polar,cfar-2d-cartesian";
    fails_with(&["eval", "--count", "1", methods, "--baselines", b], "holds no parameters for");
}

#[test]
fn eval_reads_a_folder_of_labelled_drives_and_refuses_one_named_twice() {
    let dir = tempdir("folder-of-drives");
    let drives = dir.join("drives");
    for (name, seed) in [("a", "1"), ("b", "2")] {
        let out = drives.join(name);
        let o = radar_ism(
            &["simulate", "--count", "2", "--seed", seed, "--out", out.to_str().unwrap()],
            &dir,
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let baselines = root().join("results/tuned-baselines.json");
    let eval = |data: &[&Path]| {
        let mut args = vec!["eval", "--count", "10", "--methods", "cfar-1d-polar", "--baselines"];
        args.push(baselines.to_str().unwrap());
        for d in data {
            args.extend(["--data", d.to_str().unwrap()]);
        }
        radar_ism(&args, &dir)
    };
    let o = eval(&[&drives]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains(", 4 frames."), "both drives' frames");
    let a = drives.join("a");
    let o = eval(&[&a, &drives]);
    assert!(!o.status.success() && stderr(&o).contains("twice"), "{}", stderr(&o));
    let o = eval(&[&dir.join("drives").join("..")]);
    assert!(stderr(&o).contains("no manifest.json here or in its folders"), "{}", stderr(&o));
}

#[test]
fn a_run_resumed_as_another_architecture_or_a_fraction_of_no_data_is_the_callers_error() {
    let out = tempdir("resume-variant");
    let o = out.to_str().unwrap();
    let first = radar_ism(
        &["train", "--variant", "tiny", "--out", o, "--minutes", "0.02", "--epoch-frames", "8"],
        &out,
    );
    assert!(first.status.success(), "{}", stderr(&first));
    let again = radar_ism(&["train", "--variant", "fast", "--out", o, "--minutes", "0.02"], &out);
    assert_eq!(again.status.code(), Some(2), "{}", stderr(&again));
    assert!(
        stderr(&again).contains("the architecture of the run in it (tiny)"),
        "{}",
        stderr(&again)
    );
    fails_with(&["train", "--out", o, "--data-fraction", "0.5", "--minutes", "0.01"], "no --data");
}
