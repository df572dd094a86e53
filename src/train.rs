//! Training (native only): Adam at 1e-3 on frames generated on the fly from the training split,
//! each randomly rotated about the origin (an azimuth shift of the scan with the label maps
//! rotated to match, as the paper), minimising eq. (final_loss); validation IoU every epoch,
//! the best validation's weights kept (`best.bpk`, `best.json`) beside the last (`model.bpk`),
//! checkpoints with resume, progress told to an observer ([`TrainObserver`]: the CLI draws a
//! bar of it) and a metrics CSV.

use crate::datasets::FrameSource;
use crate::error::{Error, Result};
use crate::eval::{Confusion, Masks};
use crate::geometry::{CartesianMap, PolarScan, rotate_map_nearest};
use crate::loss::{LossConfig, Targets, variational_loss_with_noise};
use crate::model::grad::{HostTargets, StepTimes, loss_noise};
use crate::model::{Ism, IsmConfig, scans_to_input, scans_to_tensor};
use crate::sim::{Dataset, Frame, SimConfig, Split};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod progress;
use progress::Window;
pub use progress::{LogProgress, StepProgress, TrainObserver, Validation};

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
    /// CPU backend: `flex`, or `ndarray` in a build with the `ndarray` feature.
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
    /// How gradients are computed: on the CPU by hand (the default) or by burn's autodiff.
    #[serde(default)]
    pub trainer: Trainer,
}

/// How a training step computes its gradients. Both draw the same reparameterisation noise
/// ([`crate::model::grad::loss_noise`]) and register the gradients with burn's Adam, so they
/// follow the same curve (tested); the CPU trainer is 3-5x faster on a CPU device.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trainer {
    /// The forward pass, loss and backward pass written out for the CPU
    /// ([`Ism::train_step_cpu`]).
    #[default]
    Cpu,
    /// burn's autodiff over the tensor path ([`Ism::forward_tensor`]), as any device runs it.
    Autodiff,
}

impl std::str::FromStr for Trainer {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "autodiff" => Ok(Self::Autodiff),
            _ => Err(Error::param("trainer", "cpu or autodiff", s)),
        }
    }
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
            trainer: Trainer::Cpu,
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
        if !(1..=100_000).contains(&self.validation_frames) {
            return Err(Error::param(
                "validation_frames",
                "1 to 100000 frames",
                self.validation_frames,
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

/// A training example: scan and targets after the random rotation.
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
    Ok(host_targets(examples, cfg)?.to_tensors(cfg.cartesian.height, cfg.cartesian.width, device))
}

/// Batch targets on the host: `y`, `I(o = 1)` and `I(o = 0)`, the vehicle's own square
/// carrying no label.
pub fn host_targets(examples: &[Example], cfg: &IsmConfig) -> Result<HostTargets> {
    let n = cfg.cartesian.len();
    let b = examples.len();
    for e in examples {
        e.labels.ensure_on("an example's labels", &cfg.cartesian)?;
        e.observability.ensure_on("an example's observability", &cfg.cartesian)?;
    }
    let mut y = Vec::with_capacity(b * n);
    let mut obs = Vec::with_capacity(b * n);
    let mut un = Vec::with_capacity(b * n);
    let masks = Masks::new(&cfg.cartesian, f64::INFINITY);
    use crate::labels::observability::{OBSERVED, PARTIAL, UNOBSERVED};
    for e in examples {
        for c in 0..n {
            let o = if masks.vehicle[c] { PARTIAL } else { e.observability[c] };
            y.push(e.labels[c] as f32);
            obs.push((o == OBSERVED) as u8 as f32);
            un.push((o == UNOBSERVED) as u8 as f32);
        }
    }
    Ok(HostTargets { batch: b, occupied: y, observed: obs, unobserved: un })
}

/// One step's outcome before the optimiser: the loss's parts, the gradients as burn's
/// optimiser takes them, where the time went.
struct Computed {
    total: f64,
    likelihood: f64,
    kl: f64,
    gradients: GradientsParams,
    times: StepTimes,
}

/// The loss and gradients of `examples` for `model` (on the autodiff device), by `trainer`.
fn compute_step(
    model: &Ism,
    examples: &[Example],
    cfg: &TrainConfig,
    noise_seed: u64,
    device: &Device,
    inner: &Device,
) -> Result<Computed> {
    let scans: Vec<&PolarScan> = examples.iter().map(|e| &e.scan).collect();
    let input = scans_to_input(&scans, &cfg.model)?;
    let targets = host_targets(examples, &cfg.model)?;
    let (a, r) = (cfg.model.polar.azimuths, cfg.model.polar.range_bins);
    let (h, w) = (cfg.model.cartesian.height, cfg.model.cartesian.width);
    match cfg.trainer {
        Trainer::Cpu => {
            let step = model.train_step_cpu(&input, &targets, &cfg.loss, noise_seed)?;
            Ok(Computed {
                total: step.total,
                likelihood: step.likelihood,
                kl: step.kl,
                gradients: model.register_gradients(&step.gradients, inner),
                times: step.times,
            })
        }
        Trainer::Autodiff => {
            let b = examples.len();
            let clock = Instant::now();
            let x = Tensor::<4>::from_data(TensorData::new(input, [b, 1, a, r]), device);
            let out = model.forward_tensor(x);
            let forward_s = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let samples = cfg.loss.samples;
            let eps = Tensor::<5>::from_data(
                TensorData::new(loss_noise(noise_seed, b, h, w, samples), [samples, b, 1, h, w]),
                device,
            );
            let parts = variational_loss_with_noise(
                &out,
                &targets.to_tensors(h, w, device),
                &cfg.loss,
                eps,
            );
            let values =
                [parts.total.clone(), parts.likelihood.clone(), parts.kl.clone()].map(|v| {
                    v.into_data().try_into_vec::<f32>().map(|v| v[0] as f64).unwrap_or(f64::NAN)
                });
            let loss_s = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let gradients = GradientsParams::from_grads(parts.total.backward(), model);
            Ok(Computed {
                total: values[0],
                likelihood: values[1],
                kl: values[2],
                gradients,
                times: StepTimes { forward_s, loss_s, backward_s: clock.elapsed().as_secs_f64() },
            })
        }
    }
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

/// Trains into `out` (resuming from its checkpoint if one exists), logging its progress as
/// [`LogProgress`] does.
pub fn train(cfg: &TrainConfig, out: &Path) -> Result<PathBuf> {
    train_observed(cfg, out, &mut LogProgress)
}

/// [`train`], telling `observer` of every step and validation.
pub fn train_observed(
    cfg: &TrainConfig,
    out: &Path,
    observer: &mut dyn TrainObserver,
) -> Result<PathBuf> {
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
            "step,epoch,frames_seen,elapsed_s,loss,likelihood,kl,frames_per_s,val_occupied_iou,val_free_iou,val_mean_iou,eta_s,data_s,forward_s,loss_s,backward_s,optimiser_s"
        )?;
    }
    let budget_s = cfg.minutes * 60.0;
    let session = Instant::now();
    let start_elapsed = state.elapsed_s;
    let mut last_ck = Instant::now();
    let per = cfg.sim.frames_per_drive as u64;
    let inner = crate::device::named(&cfg.backend, false)?;
    // The examples of the `batch` frames from position `base` of the training stream.
    let make_examples = |base: u64| -> Result<Vec<Example>> {
        (0..cfg.batch as u64)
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
                Ok(rotate_example(&f, &cfg.sim, rot))
            })
            .collect()
    };
    let mut window = Window::default();
    let mut prefetched: Option<Vec<Example>> = None;
    while state.elapsed_s < budget_s {
        let t0 = Instant::now();
        // Frames of the step: spread over drives (one frame per drive per step) for diversity.
        // The next step's are simulated while this one trains.
        let examples = match prefetched.take() {
            Some(e) => e,
            None => make_examples(state.frames_seen)?,
        };
        let data_s = t0.elapsed().as_secs_f64();
        let noise_seed = crate::sim::rng::mix(cfg.seed ^ 0x6e6f_6973_6500 ^ state.step);
        let next_base = state.frames_seen + cfg.batch as u64;
        let (next, computed) = rayon::join(
            || make_examples(next_base),
            || compute_step(&model, &examples, cfg, noise_seed, &device, &inner),
        );
        let computed = computed?;
        prefetched = Some(next?);
        let values = [computed.total, computed.likelihood, computed.kl];
        if !values[0].is_finite() {
            return Err(Error::data(format!("loss became {} at step {}", values[0], state.step)));
        }
        let clock = Instant::now();
        model = optim.step(cfg.learning_rate, model, computed.gradients);
        let optimiser_s = clock.elapsed().as_secs_f64();
        state.step += 1;
        state.frames_seen += cfg.batch as u64;
        state.elapsed_s = start_elapsed + session.elapsed().as_secs_f64();
        let step_s = t0.elapsed().as_secs_f64();
        window.add(values, cfg.batch, step_s, data_s, computed.times, optimiser_s);
        let fps = window.frames_per_s();
        observer.step(&StepProgress {
            step: state.step,
            elapsed_s: state.elapsed_s,
            budget_s,
            frames_per_s: fps,
            loss: values,
        });
        let epoch_done = state.frames_seen / cfg.epoch_frames as u64 > state.epoch;
        let finished = state.elapsed_s >= budget_s;
        let (mut vo, mut vf, mut vm) = (f64::NAN, f64::NAN, f64::NAN);
        if epoch_done || finished {
            state.epoch = state.frames_seen / cfg.epoch_frames as u64;
            let c = validate(&model.valid(), &val_frames, &infer_device)?;
            (vo, vf, vm) = (c.iou_occupied(), c.iou_free(), c.iou_mean());
            observer.validated(&Validation {
                epoch: state.epoch,
                frames_seen: state.frames_seen,
                occupied_iou: vo,
                free_iou: vf,
                mean_iou: vm,
            });
            if vm.is_finite() && (vm > state.best_val_mean_iou || !out.join("best.bpk").exists()) {
                // The best validation weights so far, beside the last ones `model.bpk` gets:
                // at batch 4 validation swings by several points between epochs, and the last
                // was the worst of a 60-minute run (MODEL.md, stage 4 of `map`).
                let best = serde_json::json!({
                    "epoch": state.epoch,
                    "frames_seen": state.frames_seen,
                    "occupied_iou": vo,
                    "free_iou": vf,
                    "mean_iou": vm,
                });
                let (weights, record) = (out.join("best.bpk"), out.join("best.json"));
                let bytes = model.valid().to_bytes()?;
                let text = serde_json::to_string_pretty(&best).expect("json");
                crate::files::write_set_atomic(&[(&weights, &bytes), (&record, text.as_bytes())])?;
            }
            state.best_val_mean_iou = state.best_val_mean_iou.max(vm);
        }
        if window.steps >= 10 || epoch_done || finished {
            let n = window.steps as f64;
            let t = &window.times;
            writeln!(
                metrics,
                "{},{},{},{:.1},{:.5},{:.5},{:.5},{:.3},{vo:.4},{vf:.4},{vm:.4},{:.0},{:.4},{:.4},{:.4},{:.4},{:.4}",
                state.step,
                state.epoch,
                state.frames_seen,
                state.elapsed_s,
                window.loss[0] / n,
                window.loss[1] / n,
                window.loss[2] / n,
                fps,
                (budget_s - state.elapsed_s).max(0.0),
                window.data_s / n,
                t.forward_s / n,
                t.loss_s / n,
                t.backward_s / n,
                window.optimiser_s / n,
            )?;
            metrics.flush()?;
            window = Window::default();
        }
        if last_ck.elapsed().as_secs_f64() > cfg.checkpoint_minutes * 60.0 || finished {
            save_checkpoint(&ck, &model, &optim, &state)?;
            last_ck = Instant::now();
        }
    }
    // The weights, their architecture and the summary as one set: a crash or a full disk never
    // leaves a truncated `model.bpk` beside a `model.json` that vouches for it.
    let weights = out.join("model.bpk");
    let (model_json, summary_json) = (out.join("model.json"), out.join("summary.json"));
    let bytes = model.valid().to_bytes()?;
    let architecture = serde_json::to_string_pretty(&cfg.model).expect("json");
    let summary = serde_json::to_string_pretty(&serde_json::json!({"steps": state.step, "frames_seen": state.frames_seen, "elapsed_s": state.elapsed_s, "best_val_mean_iou": state.best_val_mean_iou, "batch": cfg.batch, "backend": cfg.backend, "trainer": cfg.trainer})).expect("json");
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::CartesianMap;
    use crate::sim::rng::SimRng;

    /// Examples with structure (a bright ring in the scan where the labels are occupied).
    fn examples(cfg: &IsmConfig, count: usize, seed: u64) -> Vec<Example> {
        let mut rng = SimRng::new(seed);
        (0..count)
            .map(|_| {
                let ring = rng.below(cfg.polar.range_bins as u64) as usize;
                let values = (0..cfg.polar.len())
                    .map(|i| {
                        let bright = i % cfg.polar.range_bins == ring;
                        (if bright { 0.8 } else { 0.2 } + 0.05 * rng.normal()).clamp(0.0, 1.0)
                            as f32
                    })
                    .collect();
                let n = cfg.cartesian.len();
                let labels = (0..n).map(|_| rng.chance(0.1) as u8).collect();
                let observability = (0..n).map(|_| rng.below(3) as u8).collect();
                Example {
                    scan: PolarScan::new(cfg.polar, values).unwrap(),
                    labels: CartesianMap::new(cfg.cartesian, labels).unwrap(),
                    observability: CartesianMap::new(cfg.cartesian, observability).unwrap(),
                }
            })
            .collect()
    }

    /// The losses of `steps` steps of `trainer` from the weights `start` on the same batches.
    fn curve(trainer: Trainer, start: &[u8], steps: usize) -> (Vec<f64>, Vec<f32>) {
        let mut cfg = TrainConfig::new(IsmConfig::variant("tiny").unwrap());
        cfg.trainer = trainer;
        cfg.loss.samples = 4;
        cfg.learning_rate = 1e-2;
        let (device, inner) = (crate::device::cpu().autodiff(), crate::device::cpu());
        let mut model = Ism::from_bytes(&cfg.model, start, &device).unwrap();
        let mut optim = AdamConfig::new().init();
        let mut losses = Vec::new();
        for step in 0..steps {
            let batch = examples(&cfg.model, 2, step as u64);
            let c = compute_step(&model, &batch, &cfg, step as u64, &device, &inner).unwrap();
            losses.push(c.total);
            model = optim.step(cfg.learning_rate, model, c.gradients);
        }
        // What the trained model says of a fixed scan.
        let probe = examples(&cfg.model, 1, 99);
        let x = scans_to_tensor(&[&probe[0].scan], &cfg.model, &inner).unwrap();
        let mu = model.valid().forward(x).mu.into_data().try_into_vec::<f32>().unwrap();
        (losses, mu)
    }

    #[test]
    fn both_trainers_follow_the_same_loss_curve() {
        let tiny = IsmConfig::variant("tiny").unwrap();
        let start = tiny.init(&crate::device::cpu()).unwrap().to_bytes().unwrap();
        let (cpu, cpu_head) = curve(Trainer::Cpu, &start, 8);
        let (autodiff, autodiff_head) = curve(Trainer::Autodiff, &start, 8);
        for (step, (a, b)) in cpu.iter().zip(&autodiff).enumerate() {
            assert!((a - b).abs() <= 1e-4 * b.abs(), "step {step}: {a} against {b}");
        }
        // Eight Adam steps at 1e-2 moved the weights, and moved them alike.
        assert!(cpu.last() != cpu.first());
        for (a, b) in cpu_head.iter().zip(&autodiff_head) {
            assert!((a - b).abs() < 1e-3 * b.abs().max(1.0), "{a} against {b}");
        }
    }

    /// What a run told its observer.
    #[derive(Default)]
    struct Heard {
        steps: Vec<StepProgress>,
        validations: Vec<Validation>,
    }

    impl TrainObserver for Heard {
        fn step(&mut self, p: &StepProgress) {
            self.steps.push(*p);
        }
        fn validated(&mut self, v: &Validation) {
            self.validations.push(*v);
        }
    }

    #[test]
    fn an_observer_hears_every_step_and_validation_in_order() {
        let out = std::env::temp_dir().join(format!("radar-ism-observer-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut cfg = TrainConfig::new(IsmConfig::variant("tiny").unwrap());
        (cfg.minutes, cfg.epoch_frames, cfg.validation_frames, cfg.batch) = (0.01, 8, 2, 2);
        let mut heard = Heard::default();
        train_observed(&cfg, &out, &mut heard).unwrap();
        let steps: Vec<u64> = heard.steps.iter().map(|p| p.step).collect();
        assert_eq!(steps, (1..=steps.len() as u64).collect::<Vec<_>>());
        let last = heard.steps.last().unwrap();
        assert!(last.elapsed_s >= last.budget_s && last.budget_s == 0.6 && last.eta_s() == 0.0);
        assert!(heard.steps.iter().all(|p| p.frames_per_s > 0.0 && p.loss[0].is_finite()));
        // An epoch every 8 frames (4 steps), and one more at the end.
        assert!(!heard.validations.is_empty());
        // The best validation's weights are kept beside the last, with when they were.
        let best: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("best.json")).unwrap()).unwrap();
        let top = heard.validations.iter().map(|v| v.mean_iou).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(best["mean_iou"].as_f64().unwrap(), top);
        assert!(out.join("best.bpk").exists());
        assert_eq!(heard.validations.last().unwrap().frames_seen, 2 * steps.len() as u64);
        let p = StepProgress {
            step: 7,
            elapsed_s: 1.0,
            budget_s: 3.0,
            frames_per_s: 2.5,
            loss: [1.5, 0.5, 1.0],
        };
        assert_eq!(p.message(), "step 7 loss 1.5000 (lik 0.5000 kl 1.0000) 2.50 frames/s");
        assert_eq!(p.eta_s(), 2.0);
        let v = Validation {
            epoch: 2,
            frames_seen: 16,
            occupied_iou: 0.25,
            free_iou: 0.75,
            mean_iou: 0.5,
        };
        assert_eq!(
            v.line(),
            "epoch 2 (16 frames): validation IoU occupied 0.250 free 0.750 mean 0.500"
        );
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn trainer_names_parse() {
        assert_eq!("cpu".parse::<Trainer>().unwrap(), Trainer::Cpu);
        assert_eq!("autodiff".parse::<Trainer>().unwrap(), Trainer::Autodiff);
        assert!("gpu".parse::<Trainer>().unwrap_err().to_string().contains("cpu or autodiff"));
        // A run written before the choice existed resumes with the CPU trainer.
        let cfg = TrainConfig::new(IsmConfig::variant("tiny").unwrap());
        let mut json = serde_json::to_value(&cfg).unwrap();
        json.as_object_mut().unwrap().remove("trainer");
        let read: TrainConfig = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(read.trainer, Trainer::Cpu);
        // And one written while `--augment` existed (the option is gone; its flag is ignored).
        json["augment"] = true.into();
        assert!(serde_json::from_value::<TrainConfig>(json).is_ok());
    }
}
