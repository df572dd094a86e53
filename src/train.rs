//! Training (native only): Adam at 1e-3 on frames generated on the fly from the training split,
//! each randomly rotated about the origin (an azimuth shift of the scan with the label maps
//! rotated to match, as the paper), minimising eq. (final_loss); validation IoU every epoch,
//! checkpoints with resume, a progress bar and a metrics CSV.

use crate::augment::Nuisances;
use crate::datasets::FrameSource;
use crate::error::{Error, Result};
use crate::eval::{Confusion, Masks};
use crate::geometry::{CartesianMap, PolarScan, rotate_map_nearest};
use crate::loss::{LossConfig, Targets, variational_loss};
use crate::model::{Ism, IsmConfig, scans_to_tensor};
use crate::sim::{Dataset, Frame, SimConfig, Split};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Everything a training run depends on (saved as `train.json` beside the weights).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    /// The architecture.
    pub model: IsmConfig,
    /// The loss.
    pub loss: LossConfig,
    /// The simulator producing the frames.
    pub sim: SimConfig,
    /// Frames per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Wall-clock budget of training (minutes, across resumes).
    pub minutes: f64,
    /// Frames per epoch (validation after each).
    pub epoch_frames: usize,
    /// Validation frames (fixed).
    pub validation_frames: usize,
    /// Seed of the training stream.
    pub seed: u64,
    /// Minutes between checkpoints.
    pub checkpoint_minutes: f64,
    /// CPU backend: `flex` or `ndarray`.
    pub backend: String,
    /// Weights to start from (a fine-tune) instead of a fresh initialisation.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Labelled folders (`simulate` or `label` output) to train on besides the simulator.
    #[serde(default)]
    pub data: Vec<PathBuf>,
    /// Fraction of the training frames drawn from `data` (the rest from the simulator).
    #[serde(default = "all_from_data")]
    pub data_fraction: f64,
    /// Whether each training example is given nuisances real scans show (a range tail behind
    /// returns, weak clutter, a wider beam: [`crate::augment`]), the labels unchanged.
    #[serde(default)]
    pub augment: bool,
}

fn all_from_data() -> f64 {
    1.0
}

impl TrainConfig {
    /// Defaults for a variant.
    pub fn new(model: IsmConfig) -> Self {
        let sim =
            SimConfig { polar: model.polar, cartesian: model.cartesian, ..SimConfig::default() };
        Self {
            model,
            loss: LossConfig::default(),
            sim,
            batch: 4,
            learning_rate: 1e-3,
            minutes: 60.0,
            epoch_frames: 400,
            validation_frames: 24,
            seed: 1,
            checkpoint_minutes: 5.0,
            backend: "flex".into(),
            init: None,
            data: Vec::new(),
            data_fraction: 1.0,
            augment: false,
        }
    }

    fn validate(&self) -> Result<()> {
        self.model.validate()?;
        self.loss.validate()?;
        self.sim.validate()?;
        if self.sim.polar != self.model.polar || self.sim.cartesian != self.model.cartesian {
            return Err(Error::param(
                "sim grids",
                "the model's polar and Cartesian grids",
                "other grids",
            ));
        }
        if self.epoch_frames == 0 {
            return Err(Error::param("epoch_frames", "at least 1 frame per epoch", 0));
        }
        if !(self.minutes.is_finite() && self.minutes > 0.0) {
            return Err(Error::param("minutes", "a positive number of minutes", self.minutes));
        }
        if !(1..=64).contains(&self.batch) {
            return Err(Error::param("batch", "1 to 64", self.batch));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate < 1.0) {
            return Err(Error::param("learning_rate", "a rate in (0, 1)", self.learning_rate));
        }
        if !(0.0..=1.0).contains(&self.data_fraction) {
            return Err(Error::param("data_fraction", "a fraction in [0, 1]", self.data_fraction));
        }
        if self.data.is_empty() && self.data_fraction != 1.0 {
            return Err(Error::param(
                "data_fraction",
                "labelled folders to draw that fraction from (--data)",
                format!("{} and no --data", self.data_fraction),
            ));
        }
        Ok(())
    }
}

/// A training example: scan and targets after augmentation.
pub struct Example {
    /// The scan, rotated.
    pub scan: PolarScan,
    /// `y`, rotated.
    pub labels: CartesianMap<u8>,
    /// `o`, rotated.
    pub observability: CartesianMap<u8>,
}

/// Rotates a frame by `k` azimuth rows: scan shifted, label maps rotated to match.
pub fn rotate_example(frame: &Frame, sim: &SimConfig, k: usize) -> Example {
    let angle = k as f64 * sim.polar.azimuth_step_rad();
    let rotated = |m: &CartesianMap<u8>| {
        let g = *m.grid();
        CartesianMap::new(g, rotate_map_nearest(m, &g, angle, 0)).expect("rotation keeps the grid")
    };
    Example {
        scan: frame.scan.shifted(k),
        labels: rotated(&frame.labels),
        observability: rotated(&frame.observability),
    }
}

/// Batch targets as tensors (an error if an example's maps are not on the model's grid).
pub fn targets(examples: &[Example], cfg: &IsmConfig, device: &Device) -> Result<Targets> {
    let (h, w) = (cfg.cartesian.height, cfg.cartesian.width);
    let b = examples.len();
    for e in examples {
        e.labels.ensure_on("an example's labels", &cfg.cartesian)?;
        e.observability.ensure_on("an example's observability", &cfg.cartesian)?;
    }
    let mut y = Vec::with_capacity(b * h * w);
    let mut obs = Vec::with_capacity(b * h * w);
    let mut un = Vec::with_capacity(b * h * w);
    let masks = Masks::new(&cfg.cartesian, f64::INFINITY);
    use crate::labels::observability::{OBSERVED, PARTIAL, UNOBSERVED};
    for e in examples {
        for c in 0..h * w {
            // The vehicle's own square carries no label.
            let o = if masks.vehicle[c] { PARTIAL } else { e.observability[c] };
            y.push(e.labels[c] as f32);
            obs.push((o == OBSERVED) as u8 as f32);
            un.push((o == UNOBSERVED) as u8 as f32);
        }
    }
    let t = |v: Vec<f32>| Tensor::<4>::from_data(TensorData::new(v, [b, 1, h, w]), device);
    Ok(Targets { occupied: t(y), observed: t(obs), unobserved: t(un) })
}

#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
struct State {
    step: u64,
    frames_seen: u64,
    elapsed_s: f64,
    epoch: u64,
    best_val_mean_iou: f64,
}

/// Validation IoU on fixed frames (the paper's protocol).
pub fn validate(model: &Ism, frames: &[Frame], device: &Device) -> Result<Confusion> {
    let cfg = model.config().clone();
    let masks = Masks::new(&cfg.cartesian, cfg.polar.max_range_m());
    let mut total = Confusion::default();
    for chunk in frames.chunks(4) {
        let scans: Vec<&PolarScan> = chunk.iter().map(|f| &f.scan).collect();
        let x = scans_to_tensor(&scans, &cfg, device)?;
        let p = model
            .forward(x)
            .probability()
            .into_data()
            .try_into_vec::<f32>()
            .map_err(|e| Error::data(format!("{e:?}")))?;
        let n = cfg.cartesian.len();
        for (k, f) in chunk.iter().enumerate() {
            let pred: Vec<bool> = p[k * n..(k + 1) * n].iter().map(|&v| v > 0.5).collect();
            total.merge(
                &crate::eval::score_frame(&pred, &f.labels, &f.observability, &f.truth, &masks)?
                    .observed,
            );
        }
    }
    Ok(total)
}

/// Why a checkpoint in `out` does not load, where the run that wrote it (its `train.json`) had
/// another architecture than `cfg`'s: the caller's mistake (another `--variant`, or the `--out`
/// of another run), said in place of burn's long shape mismatch.
fn another_architectures_run(cfg: &TrainConfig, out: &Path) -> Option<Error> {
    let before: serde_json::Value =
        serde_json::from_slice(&crate::error::read_file(&out.join("train.json")).ok()?).ok()?;
    if before["model"] == serde_json::to_value(&cfg.model).expect("json") {
        return None;
    }
    Some(Error::param(
        "out",
        format!(
            "a new folder, or the architecture of the run in it ({})",
            before["model"]["name"].as_str().unwrap_or("another variant")
        ),
        format!("{} resumed as {}", out.display(), cfg.model.name),
    ))
}

/// Trains into `out` (resuming from its checkpoint if one exists).
pub fn train(cfg: &TrainConfig, out: &Path) -> Result<PathBuf> {
    cfg.validate()?;
    std::fs::create_dir_all(out.join("checkpoint"))?;
    let device = crate::device::named(&cfg.backend, true)?;
    let infer_device = crate::device::named(&cfg.backend, false)?;
    let ck = out.join("checkpoint");
    let (mut model, mut optim, mut state) = if ck.join("state.json").exists() {
        let named = |path: PathBuf| {
            move |e: Error| Error::data(format!("{} (the checkpoint): {e}", path.display()))
        };
        let state: State =
            serde_json::from_slice(&crate::error::read_file(&ck.join("state.json"))?)
                .map_err(|e| Error::data(e.to_string()))
                .map_err(named(ck.join("state.json")))?;
        let model =
            Ism::from_bytes(&cfg.model, &crate::error::read_file(&ck.join("model.bpk"))?, &device)
                .map_err(|e| {
                    another_architectures_run(cfg, out)
                        .unwrap_or_else(|| named(ck.join("model.bpk"))(e))
                })?;
        let record = burn::optim::OptimizerRecord::load(ck.join("optim.bpk"))
            .map_err(|e| Error::io_other(ck.join("optim.bpk").display(), e))?;
        let optim = AdamConfig::new().init().load_record(record);
        crate::note!(
            "resuming at step {} ({} frames, {:.1} min)",
            state.step,
            state.frames_seen,
            state.elapsed_s / 60.0
        );
        (model, optim, state)
    } else if let Some(init) = &cfg.init {
        let bytes = crate::error::read_file(init)?;
        crate::note!("starting from {}", init.display());
        let model = Ism::from_bytes(&cfg.model, &bytes, &device)
            .map_err(|e| Error::data(format!("{} (--init): {e}", init.display())))?;
        (model, AdamConfig::new().init(), State::default())
    } else {
        (cfg.model.init(&device)?, AdamConfig::new().init(), State::default())
    };
    crate::files::write_atomic(
        &out.join("train.json"),
        serde_json::to_string_pretty(cfg).expect("json").as_bytes(),
    )?;
    let train_set = Dataset::new(cfg.sim.clone(), Split::Train, cfg.seed)?;
    let folders = if cfg.data.is_empty() {
        None
    } else {
        let f = crate::datasets::Folders::open(&cfg.data)?;
        f.expect_grids(&cfg.model.polar, &cfg.model.cartesian)?;
        Some(f)
    };
    let val_set = Dataset::new(cfg.sim.clone(), Split::Validation, cfg.seed)?;
    let val_frames: Vec<Frame> = (0..cfg.validation_frames)
        .into_par_iter()
        .map(|i| val_set.frame(i * 7))
        .collect::<Result<_>>()?;
    let metrics_path = out.join("metrics.csv");
    let new_file = !metrics_path.exists();
    let mut metrics = std::fs::OpenOptions::new().create(true).append(true).open(&metrics_path)?;
    if new_file {
        writeln!(
            metrics,
            "step,epoch,frames_seen,elapsed_s,loss,likelihood,kl,frames_per_s,val_occupied_iou,val_free_iou,val_mean_iou"
        )?;
    }
    let budget_s = cfg.minutes * 60.0;
    let bar = indicatif::ProgressBar::new(budget_s as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("train [{bar:30}] {pos}/{len}s {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    let session = Instant::now();
    let start_elapsed = state.elapsed_s;
    let mut last_ck = Instant::now();
    let per = cfg.sim.frames_per_drive as u64;
    let (mut run_loss, mut run_lik, mut run_kl, mut run_n) = (0.0, 0.0, 0.0, 0u32);
    while state.elapsed_s < budget_s {
        let t0 = Instant::now();
        // Frames of the step: spread over drives (one frame per drive per step) for diversity.
        let base = state.frames_seen;
        let examples: Vec<Example> = (0..cfg.batch as u64)
            .into_par_iter()
            .map(|k| {
                let i = base + k;
                let index = ((i * 2_654_435_761) % (1u64 << 40)) / per * per + (i % per);
                // A labelled folder's frame for `data_fraction` of the stream, by a hash of the
                // frame's position (so a resumed run draws the same sequence).
                let draw = crate::sim::rng::mix(cfg.seed ^ i ^ 0x6461_7461);
                let f = match &folders {
                    Some(folders) if (draw % 1_000_000) as f64 / 1e6 < cfg.data_fraction => {
                        let n = folders.count().unwrap_or(1) as u64;
                        folders.frame((crate::sim::rng::mix(draw) % n) as usize)?
                    }
                    _ => train_set.frame(index as usize)?,
                };
                let rot = crate::sim::rng::mix(cfg.seed ^ i) as usize % cfg.sim.polar.azimuths;
                let mut example = rotate_example(&f, &cfg.sim, rot);
                if cfg.augment {
                    let seed = crate::sim::rng::mix(cfg.seed ^ i ^ 0x6175_6720);
                    example.scan = Nuisances::draw(seed).apply(&example.scan, seed);
                }
                Ok(example)
            })
            .collect::<Result<_>>()?;
        let scans: Vec<&PolarScan> = examples.iter().map(|e| &e.scan).collect();
        let x = scans_to_tensor(&scans, &cfg.model, &device)?;
        let t = targets(&examples, &cfg.model, &device)?;
        let outp = model.forward(x);
        let parts = variational_loss(&outp, &t, &cfg.loss);
        let grads = parts.total.backward();
        let values = [parts.total.clone(), parts.likelihood.clone(), parts.kl.clone()]
            .map(|v| v.into_data().try_into_vec::<f32>().map(|v| v[0] as f64).unwrap_or(f64::NAN));
        if !values[0].is_finite() {
            return Err(Error::data(format!("loss became {} at step {}", values[0], state.step)));
        }
        let grads = GradientsParams::from_grads(grads, &model);
        model = optim.step(cfg.learning_rate, model, grads);
        state.step += 1;
        state.frames_seen += cfg.batch as u64;
        state.elapsed_s = start_elapsed + session.elapsed().as_secs_f64();
        run_loss += values[0];
        run_lik += values[1];
        run_kl += values[2];
        run_n += 1;
        let fps = cfg.batch as f64 / t0.elapsed().as_secs_f64();
        bar.set_position(state.elapsed_s.min(budget_s) as u64);
        let msg = format!(
            "step {} loss {:.4} (lik {:.4} kl {:.4}) {:.2} frames/s",
            state.step, values[0], values[1], values[2], fps
        );
        // Without a terminal the bar draws nothing: log plain lines instead.
        if bar.is_hidden() && state.step % 10 == 0 {
            crate::note!("[{:.1} min] {msg}", state.elapsed_s / 60.0);
        }
        bar.set_message(msg);
        let epoch_done = state.frames_seen / cfg.epoch_frames as u64 > state.epoch;
        let finished = state.elapsed_s >= budget_s;
        let (mut vo, mut vf, mut vm) = (f64::NAN, f64::NAN, f64::NAN);
        if epoch_done || finished {
            state.epoch = state.frames_seen / cfg.epoch_frames as u64;
            let c = validate(&model.valid(), &val_frames, &infer_device)?;
            (vo, vf, vm) = (c.iou_occupied(), c.iou_free(), c.iou_mean());
            let line = format!(
                "epoch {} ({} frames): validation IoU occupied {vo:.3} free {vf:.3} mean {vm:.3}",
                state.epoch, state.frames_seen
            );
            if bar.is_hidden() {
                crate::note!("{line}");
            } else {
                bar.println(line);
            }
            state.best_val_mean_iou = state.best_val_mean_iou.max(vm);
        }
        if run_n >= 10 || epoch_done || finished {
            writeln!(
                metrics,
                "{},{},{},{:.1},{:.5},{:.5},{:.5},{:.3},{vo:.4},{vf:.4},{vm:.4}",
                state.step,
                state.epoch,
                state.frames_seen,
                state.elapsed_s,
                run_loss / run_n as f64,
                run_lik / run_n as f64,
                run_kl / run_n as f64,
                fps
            )?;
            metrics.flush()?;
            (run_loss, run_lik, run_kl, run_n) = (0.0, 0.0, 0.0, 0);
        }
        if last_ck.elapsed().as_secs_f64() > cfg.checkpoint_minutes * 60.0 || finished {
            save_checkpoint(&ck, &model, &optim, &state)?;
            last_ck = Instant::now();
        }
    }
    bar.finish();
    // The weights, their architecture and the summary as one set: a crash or a full disk never
    // leaves a truncated `model.bpk` beside a `model.json` that vouches for it.
    let weights = out.join("model.bpk");
    let (model_json, summary_json) = (out.join("model.json"), out.join("summary.json"));
    let bytes = model.valid().to_bytes()?;
    let architecture = serde_json::to_string_pretty(&cfg.model).expect("json");
    let summary = serde_json::to_string_pretty(&serde_json::json!({"steps": state.step, "frames_seen": state.frames_seen, "elapsed_s": state.elapsed_s, "best_val_mean_iou": state.best_val_mean_iou, "batch": cfg.batch, "backend": cfg.backend})).expect("json");
    crate::files::write_set_atomic(&[
        (&weights, &bytes),
        (&model_json, architecture.as_bytes()),
        (&summary_json, summary.as_bytes()),
    ])?;
    Ok(weights)
}

fn save_checkpoint(
    dir: &Path,
    model: &Ism,
    optim: &burn::optim::ModuleOptimizer,
    state: &State,
) -> Result<()> {
    crate::files::write_atomic(&dir.join("model.bpk"), &model.clone().to_bytes()?)?;
    // burn writes the optimiser's record to a path itself: a stale temporary (or a link planted
    // under its name) is removed first, and the record's target checked as ours are.
    let (optim_tmp, optim_path) = (dir.join("optim.bpk.tmp"), dir.join("optim.bpk"));
    crate::files::check_target(&optim_path)?;
    match std::fs::remove_file(&optim_tmp) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(Error::io(optim_tmp.display(), e));
        }
        _ => {}
    }
    optim.to_record().save(&optim_tmp).map_err(|e| Error::io_other(optim_tmp.display(), e))?;
    std::fs::rename(&optim_tmp, &optim_path).map_err(|e| Error::io(optim_path.display(), e))?;
    crate::files::write_atomic(
        &dir.join("state.json"),
        serde_json::to_string(state).expect("json").as_bytes(),
    )?;
    Ok(())
}
