//! Corrupt, truncated and wrongly shaped Navtech PNGs get errors, never panics: a seeded
//! mutation sweep over a valid scan (a cheap, deterministic stand-in for coverage-guided fuzzing,
//! run on every `cargo test`), plus hand-made cases.

#![cfg(not(target_arch = "wasm32"))]

use radar_ism::geometry::PolarGrid;
use radar_ism::navtech::NavtechScan;
use radar_ism::sim::rng::SimRng;

fn valid_png() -> Vec<u8> {
    let grid = PolarGrid::new(16, 40, 0.3).unwrap();
    let power: Vec<u8> = (0..grid.len()).map(|i| (i * 13 % 251) as u8).collect();
    NavtechScan::from_grid(&grid, &power, 1_600_000_000_000_000, 250_000)
        .unwrap()
        .encode_png()
        .unwrap()
}

#[test]
fn mutated_pngs_never_panic() {
    let base = valid_png();
    let mut rng = SimRng::new(1);
    let paper = PolarGrid::paper();
    let mut decoded = 0;
    for _ in 0..3000 {
        let mut b = base.clone();
        match rng.below(4) {
            0 => {
                for _ in 0..=rng.below(8) {
                    let i = rng.below(b.len() as u64) as usize;
                    b[i] = rng.below(256) as u8;
                }
            }
            1 => b.truncate(rng.below(b.len() as u64) as usize),
            2 => {
                let i = rng.below(b.len() as u64) as usize;
                b.insert(i, rng.below(256) as u8);
            }
            _ => {
                let i = rng.below(b.len() as u64) as usize;
                b.remove(i);
            }
        }
        let r = std::panic::catch_unwind(|| {
            if let Ok(s) = NavtechScan::decode_png(&b, Some(0.3)) {
                let _ = s.to_polar_grid(&paper);
                let _ = s.to_cartesian(0.5, 64, true);
                true
            } else {
                false
            }
        });
        decoded += r.expect("decoder panicked on a mutated PNG") as usize;
    }
    assert!(decoded > 0, "some mutations (in ignored bytes) still decode");
}

#[test]
fn hand_made_bad_inputs_say_what_is_wrong() {
    let png = valid_png();
    for (bytes, want) in [(&png[..0], "empty"), (&png[..20], "PNG"), (&b"GIF89a"[..], "PNG")] {
        let e = NavtechScan::decode_png(bytes, Some(0.3)).unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    }
    assert!(
        NavtechScan::decode_png(&png, Some(-1.0))
            .unwrap_err()
            .to_string()
            .contains("range_resolution")
    );
    // An RGB image is not a Navtech scan.
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, 20, 2);
        e.set_color(png::ColorType::Rgb);
        e.write_header().unwrap().write_image_data(&[0u8; 120]).unwrap();
    }
    assert!(
        NavtechScan::decode_png(&out, Some(0.3)).unwrap_err().to_string().contains("greyscale")
    );
}

/// Inputs `cargo +nightly fuzz run navtech_decode` found (kept in tests/fixtures/fuzz/): each
/// must give an error, quickly and without a huge allocation.
#[test]
fn fuzzer_findings_stay_fixed() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).expect("tests/fixtures/fuzz") {
        let path = entry.unwrap().path();
        if path.is_dir() {
            continue; // other targets' findings: tests/bad_files.rs
        }
        let bytes = std::fs::read(path).unwrap();
        for resolution in [None, Some(0.0438)] {
            assert!(NavtechScan::decode_png(&bytes, resolution).is_err());
        }
        seen += 1;
    }
    assert!(seen > 0, "no fuzzer findings in {}", dir.display());
}
