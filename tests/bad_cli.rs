//! The native CLI against careless use (issue 16): bad options are errors that name the option
//! and exit non-zero (never a panic, never a silent success), errors about files name the
//! file, and the shipped models are found from any working directory.

#![cfg(not(target_arch = "wasm32"))]

use std::path::Path;
use std::process::{Command, Output};

fn radar_ism(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radar-ism"))
        .args(args)
        .current_dir(cwd)
        .env_remove("RADAR_ISM_MODELS")
        .output()
        .expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fails_with(args: &[&str], needle: &str) {
    let tmp = std::env::temp_dir();
    let o = radar_ism(args, &tmp);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(err.contains(needle), "{args:?}: expected {needle:?} in\n{err}");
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
            // The index's old flag name, kept as an alias of `--index`.
            "--models",
            dir.join("none.json").to_str().unwrap(),
        ],
        "none.json",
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
    let scan = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("www/samples/oxford-radar-robotcar/1547131046353776.png");
    let o = radar_ism(&["infer", scan.to_str().unwrap(), "--out", "maps"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("maps").read_dir().unwrap().count() >= 2);
}

#[test]
fn a_weights_file_that_does_not_match_its_digest_is_refused() {
    let dir = tempdir("digest");
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/models");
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
    let scan = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("www/samples/oxford-radar-robotcar/1547131046353776.png");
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

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("radar-ism-bad-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_plan_command_prints_the_structure_the_model_walks() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = radar_ism(&["plan", "www/models/fast.json"], root);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let want = radar_ism::model::IsmConfig::fast().flops_per_frame().unwrap();
    assert_eq!(plan["flops"].as_u64(), Some(want));
    assert_eq!(plan["encoder"].as_array().map(Vec::len), Some(4));
    fails_with(&["plan", "no-such-model.json"], "no-such-model.json");
}

#[test]
fn map_writes_the_ros_pair_of_the_oxford_drive_and_nothing_on_bad_poses() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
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
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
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
fn map_eval_scores_every_map_of_a_short_drive_and_refuses_an_empty_run() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = tempdir("map-eval");
    let o = out.to_str().unwrap();
    fails_with(&["map-eval", "--drives", "0", "--out", o], "drives");
    fails_with(&["map-eval", "--frames", "0", "--out", o], "frames");
    fails_with(&["map-eval", "--frames", "41", "--out", o], "1 to 40");
    fails_with(&["map-eval", "--free-margin", "0.6", "--out", o], "--hit-p");
    let args = ["map-eval", "--drives", "1", "--frames", "3", "--tune-drives", "1"];
    let r = radar_ism(
        &[&args[..], &["--model", "deep-ism", "--gamma-max", "0.8", "--hit-p", "0.65"]]
            .concat()
            .into_iter()
            .chain(["--free-margin", "0.6", "--unclamped", "--resamples", "50", "--out", o])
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
    let r = radar_ism(
        &["robustness", "--count", "2", "--out", o],
        Path::new(env!("CARGO_MANIFEST_DIR")),
    );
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
    let real = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/samples/oxford-radar-robotcar");
    let r = real.to_str().unwrap();
    // Each of these held every frame in memory until it ran out (1.2-1.9 GB a minute).
    fails_with(&["tune-baselines", "--count", "100000000", "--out", o], "1 to 10000");
    fails_with(&["tune-baselines", "--count", "0", "--out", o], "1 to 10000");
    fails_with(&["robustness", "--count", "100000000", "--out", o], "1 to 10000");
    fails_with(&["real-eval", "--real", r, "--sim-count", "100000000", "--out", o], "0 to 10000");
    fails_with(&["eval", "--methods", ",,,", "--count", "1"], "at least one method id");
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
fn a_run_before_its_first_validation_plots_its_loss_and_probit_reads_a_negative_gamma() {
    let dir = tempdir("early-run");
    let csv = dir.join("metrics.csv");
    std::fs::write(&csv, "frames_seen,loss,val_occupied_iou\n4,2.5,NaN\n8,2.1,NaN\n12,1.9,NaN\n")
        .unwrap();
    let png = dir.join("curves.png");
    let o =
        radar_ism(&["plot-training", csv.to_str().unwrap(), "--out", png.to_str().unwrap()], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // A negative value is the parameter's fault, not an unknown flag.
    fails_with(
        &["probit", "--mu", "0", "--gamma", "-1"],
        "expected a finite standard deviation >= 0, got -1",
    );
}

#[test]
fn a_report_or_notes_to_a_full_disk_or_a_closed_pipe_are_no_panic() {
    let dir = tempdir("stdout");
    let plan = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/models/fast.json");
    let plan = plan.to_str().unwrap();
    if let Ok(full) = std::fs::File::create("/dev/full") {
        let o = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
            .args(["plan", plan])
            .stdout(full)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(74), "{err}");
        assert!(err.contains("standard output") && !err.contains("panicked"), "{err}");
    }
    // A reader that has gone (`| head -1`): the report is dropped, the command succeeds.
    let mut child = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
        .args(["probit", "--mu", "1", "--gamma", "1"])
        .current_dir(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success() && !stderr(&o).contains("panicked"), "{}", stderr(&o));
    // Notes to a reader that has gone (`infer ... 2>&1 | head -1`): the batch goes on whole.
    let scans = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/samples/oxford-radar-robotcar");
    let mut child = Command::new(env!("CARGO_BIN_EXE_radar-ism"))
        .args(["infer", scans.to_str().unwrap(), "--out", "maps"])
        .current_dir(&dir)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    assert!(child.wait().unwrap().success());
    let written = std::fs::read_dir(dir.join("maps")).unwrap().count();
    assert_eq!(written, 11 * 5 + 1, "every scan's four maps and entry, and the summary");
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
fn real_eval_reads_scans_as_infer_does_and_leaves_out_a_broken_one() {
    let dir = tempdir("real-eval-folder");
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("www/samples/oxford-radar-robotcar");
    let real = dir.join("real");
    std::fs::create_dir_all(&real).unwrap();
    let scan = std::fs::read(samples.join("1547131046353776.png")).unwrap();
    std::fs::write(real.join("1547131046353776.png"), &scan).unwrap();
    std::fs::write(real.join("1547131046353776.fig2.png"), &scan).unwrap(); // not a scan
    std::fs::write(real.join("broken.png"), &scan[..3000]).unwrap();
    // The output goes into a folder that is not there yet.
    let out = dir.join("new").join("out");
    let o = radar_ism(
        &["real-eval", "--real", real.to_str().unwrap(), "--out", out.to_str().unwrap()],
        &dir,
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("left out") && err.contains("broken.png"), "{err}");
    let md = std::fs::read_to_string(out.join("real-eval.md")).unwrap();
    assert!(md.contains("on 1 real scans"), "{md}");
    assert!(!md.contains("NaN"), "an empty zone printed NaN:\n{md}");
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
    let baselines = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/tuned-baselines.json");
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
