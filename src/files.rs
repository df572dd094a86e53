//! Files on disk: written atomically (a temporary file beside the target, then a rename), so
//! that a failed or interrupted job never leaves a half-written output and a restarted one can
//! trust every file it finds.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Refuses a target that exists and is not a regular file: a rename over a symlink, a FIFO or
/// a device (`--out /dev/null` run as root) would replace it with our file.
pub fn check_target(path: &Path) -> Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if !m.file_type().is_file() => {
            let kind = if m.file_type().is_symlink() {
                "a symbolic link"
            } else if m.is_dir() {
                "a folder"
            } else {
                "a device, FIFO or socket"
            };
            Err(Error::param(path.display().to_string(), "a regular file or a new name", kind))
        }
        _ => Ok(()),
    }
}

/// A new temporary file beside `path`, created exclusively (`O_EXCL`: a name planted before,
/// a symlink included, is never opened) under a name of this process and a counter.
fn temporary(path: &Path) -> Result<(PathBuf, std::fs::File)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    for _ in 0..16 {
        let k = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = path.with_file_name(format!(".{name}.{}-{k}.tmp", std::process::id()));
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            // Named by the target the user asked for, not our temporary's name.
            Err(e) => return Err(Error::io(path.display(), e)),
        }
    }
    Err(Error::io(
        path.display(),
        std::io::Error::new(std::io::ErrorKind::AlreadyExists, "no free temporary name"),
    ))
}

/// Writes `data` to a new temporary beside `path` and returns its name; nothing is left on
/// failure.
fn write_temporary(path: &Path, data: &[u8]) -> Result<PathBuf> {
    // The target's folder is made as `--out` folders are (`cart --out maps/a.png`).
    if let Some(folder) = path.parent().filter(|f| !f.as_os_str().is_empty()) {
        std::fs::create_dir_all(folder).map_err(|e| {
            Error::io(format!("{} (making its folder {})", path.display(), folder.display()), e)
        })?;
    }
    let (tmp, mut file) = temporary(path)?;
    if let Err(e) = file.write_all(data).and_then(|()| file.flush()) {
        // A partial temporary (a full disk) is not left behind.
        drop(file);
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path.display(), e));
    }
    Ok(tmp)
}

/// Makes folder `path` and those above it, an error naming it (a file of that name, say).
pub fn create_folder(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| Error::io(path.display(), e))
}

/// Writes `data` to `path` atomically.
pub fn write_atomic(path: &Path, data: &[u8]) -> Result<()> {
    write_set_atomic(&[(path, data)])
}

/// Writes several files atomically as one set: every target is checked and every file's
/// temporary is written first, and only when all are on disk are they renamed into place. A
/// failure while writing (a full disk, a folder that cannot be made, a target that is a folder
/// or a link) leaves the previous set as it was and no temporaries; only a failed rename, which does
/// not move data, can mix the sets.
pub fn write_set_atomic(files: &[(&Path, &[u8])]) -> Result<()> {
    for (path, _) in files {
        check_target(path)?;
    }
    let mut written: Vec<PathBuf> = Vec::with_capacity(files.len());
    for (path, data) in files {
        match write_temporary(path, data) {
            Ok(tmp) => written.push(tmp),
            Err(e) => {
                for t in &written {
                    let _ = std::fs::remove_file(t);
                }
                return Err(e);
            }
        }
    }
    for (k, ((path, _), tmp)) in files.iter().zip(&written).enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            for t in &written[k..] {
                let _ = std::fs::remove_file(t);
            }
            return Err(Error::io(path.display(), e));
        }
    }
    Ok(())
}

/// The bytes of an `.npy` file of float32 values of `shape` (row-major).
pub fn npy_f32(shape: &[u64], data: &[f32]) -> Result<Vec<u8>> {
    use npyz::WriterBuilder;
    let mut bytes = Vec::new();
    let npy = |e| Error::io("an .npy file in memory", e);
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut bytes)
        .begin_nd()
        .map_err(npy)?;
    w.extend(data.iter().copied()).map_err(npy)?;
    w.finish().map_err(npy)?;
    Ok(bytes)
}

/// Writes an `.npy` file of float32 values of `shape` (row-major), atomically.
pub fn write_npy_f32(path: &Path, shape: &[u64], data: &[f32]) -> Result<()> {
    write_atomic(path, &npy_f32(shape, data)?)
}

/// Writes a scan's outputs (name, bytes) as the folder `dir`, all or nothing (the batch
/// layout, [`crate::batch`]): into a new hidden folder beside it (named by
/// [`crate::batch::PARTIAL_PREFIX`], the scan and this process), a previous run's folder moved
/// aside, then one rename. A failure leaves the previous folder; a kill leaves at most a
/// hidden folder that [`remove_partials`] drops. Only a folder is replaced: a file or link of
/// the user's under the scan's name is refused.
pub fn write_folder_atomic(dir: &Path, files: &[(&str, &[u8])]) -> Result<()> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("scan");
    let tmp = parent.join(format!("{}{name}-{}", crate::batch::PARTIAL_PREFIX, std::process::id()));
    let old = tmp.with_file_name(format!(
        "{}{name}-{}.old",
        crate::batch::PARTIAL_PREFIX,
        std::process::id()
    ));
    let io = |p: &Path, e| Error::io(p.display(), e);
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(parent).map_err(|e| io(parent, e))?;
    std::fs::create_dir(&tmp).map_err(|e| io(&tmp, e))?;
    let mut moved_aside = false;
    let result = (|| -> Result<()> {
        for (file, data) in files {
            let path = tmp.join(file);
            std::fs::write(&path, data).map_err(|e| io(&dir.join(file), e))?;
        }
        if let Ok(m) = std::fs::symlink_metadata(dir) {
            if !m.is_dir() {
                return Err(Error::param(
                    dir.display().to_string(),
                    "a previous run's output folder or a new name (move it away or choose another --out)",
                    if m.file_type().is_symlink() { "a symbolic link" } else { "a file" },
                ));
            }
            let _ = std::fs::remove_dir_all(&old);
            std::fs::rename(dir, &old).map_err(|e| io(dir, e))?;
            moved_aside = true;
        }
        std::fs::rename(&tmp, dir).map_err(|e| io(dir, e))
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_dir_all(&tmp);
        if moved_aside && std::fs::symlink_metadata(dir).is_err() {
            let _ = std::fs::rename(&old, dir);
        }
        return Err(e);
    }
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Drops the hidden folders of scans a killed run left half-written in `out`.
pub fn remove_partials(out: &Path) {
    for e in std::fs::read_dir(out).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(crate::batch::PARTIAL_PREFIX) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The values and shape of an `.npy` file of little-endian f32 or u8 (read as `v / 255`),
/// C-ordered, with at most `max_values` values.
pub fn read_npy(bytes: &[u8], max_values: u64) -> Result<(Vec<u64>, Vec<f32>)> {
    let bad = |m: String| Error::data(format!(".npy: {m}"));
    let npy = npyz::NpyFile::new(bytes).map_err(|e| bad(e.to_string()))?;
    if npy.order() == npyz::Order::Fortran {
        return Err(bad("Fortran-ordered arrays are not supported: save it C-ordered".into()));
    }
    let shape = npy.shape().to_vec();
    let count = shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d));
    if count.is_none_or(|c| c > max_values) {
        return Err(bad(format!("shape {shape:?}: expected at most {max_values} values")));
    }
    let descr = match npy.dtype() {
        npyz::DType::Plain(t) => t.to_string(),
        other => return Err(bad(format!("dtype {other:?}: expected '<f4' or '|u1'"))),
    };
    let data = match descr.as_str() {
        "<f4" => npy.into_vec::<f32>().map_err(|e| bad(e.to_string()))?,
        "|u1" | "<u1" => npy
            .into_vec::<u8>()
            .map_err(|e| bad(e.to_string()))?
            .into_iter()
            .map(|v| v as f32 / 255.0)
            .collect(),
        d => {
            return Err(bad(format!(
                "dtype {d}: expected little-endian f32 ('<f4') or u8 ('|u1')"
            )));
        }
    };
    Ok((shape, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_that_cannot_be_written_whole_leaves_the_old_one_and_no_temporaries() {
        let dir = std::env::temp_dir().join(format!("radar-ism-set-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("map.pgm"), dir.join("map.yaml"));
        write_set_atomic(&[(&a, b"old pgm"), (&b, b"old yaml")]).unwrap();
        // The third file's folder is a file: its temporary cannot be written.
        let c = a.join("map.json");
        let e = write_set_atomic(&[(&a, b"new pgm"), (&b, b"new yaml"), (&c, b"{}")]);
        assert!(e.unwrap_err().to_string().contains("map.json"));
        assert_eq!(std::fs::read(&a).unwrap(), b"old pgm");
        assert_eq!(std::fs::read(&b).unwrap(), b"old yaml");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["map.pgm", "map.yaml"], "no temporaries left");
        // A folder that is not there yet is made.
        let d = dir.join("new").join("map.json");
        write_set_atomic(&[(&d, b"{}")]).unwrap();
        assert_eq!(std::fs::read(&d).unwrap(), b"{}");
        write_set_atomic(&[(&a, b"new pgm"), (&b, b"new yaml")]).unwrap();
        assert_eq!(std::fs::read(&b).unwrap(), b"new yaml");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_scans_folder_is_replaced_whole_and_a_file_in_its_place_is_kept() {
        let dir = std::env::temp_dir().join(format!("radar-ism-folder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let scan = dir.join("a");
        write_folder_atomic(&scan, &[("p.npy", b"1"), ("gamma.npy", b"2")]).unwrap();
        write_folder_atomic(&scan, &[("p.npy", b"3")]).unwrap();
        assert_eq!(std::fs::read(scan.join("p.npy")).unwrap(), b"3");
        assert!(!scan.join("gamma.npy").exists(), "the old set is gone whole");
        std::fs::write(dir.join("b"), b"mine").unwrap();
        assert!(write_folder_atomic(&dir.join("b"), &[("p.npy", b"1")]).is_err());
        assert_eq!(std::fs::read(dir.join("b")).unwrap(), b"mine");
        std::fs::create_dir(dir.join(".radar-ism-partial-c-1")).unwrap();
        remove_partials(&dir);
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["a", "b"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn npy_scans_of_f32_and_u8_are_read_and_others_refused() {
        let bytes = npy_f32(&[2, 3], &[0.0, 0.5, 1.0, 0.25, 0.75, 1.0]).unwrap();
        let (shape, data) = read_npy(&bytes, 100).unwrap();
        assert_eq!((shape, data[1]), (vec![2, 3], 0.5));
        assert!(read_npy(&bytes, 5).is_err(), "more values than allowed");
        assert!(read_npy(b"not npy", 100).is_err());
    }

    #[cfg(unix)]
    #[test]
    fn links_folders_and_planted_temporaries_never_take_our_bytes_elsewhere() {
        let dir = std::env::temp_dir().join(format!("radar-ism-links-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("out")).unwrap();
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, b"keep").unwrap();
        // A link as the target, and links planted under the names the old code used.
        let linked = dir.join("out").join("linked.png");
        std::os::unix::fs::symlink(&victim, &linked).unwrap();
        let e = write_atomic(&linked, b"png").unwrap_err().to_string();
        assert!(e.contains("a symbolic link"), "{e}");
        let target = dir.join("out").join("x.png");
        std::os::unix::fs::symlink(&victim, dir.join("out").join("x.png.tmp")).unwrap();
        std::os::unix::fs::symlink(&victim, dir.join("out").join(".x.png.tmp")).unwrap();
        write_atomic(&target, b"png").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"png");
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep", "the victim was not written");
        std::fs::create_dir(dir.join("out").join("folder.png")).unwrap();
        let e = write_atomic(&dir.join("out").join("folder.png"), b"png").unwrap_err();
        assert!(e.to_string().contains("a folder"), "{e}");
        let e = write_atomic(Path::new("/dev/null"), b"png").unwrap_err().to_string();
        assert!(e.contains("a device, FIFO or socket"), "{e}");
        let names: Vec<String> = std::fs::read_dir(dir.join("out"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.ends_with(".tmp") && n.starts_with(".x.png.") && n != ".x.png.tmp")
            .collect();
        assert!(names.is_empty(), "temporaries left: {names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
