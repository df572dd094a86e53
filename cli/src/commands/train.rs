//! `radar-ism train`: the deep ISM trained on frames generated on the fly (resumes from
//! OUT/checkpoint), its progress drawn as a bar.

use indicatif::{ProgressBar, ProgressStyle};
use radar_ism::Result;
use radar_ism::labels::RuleKind;
use radar_ism::train::{
    LogProgress, StepProgress, TrainConfig, TrainObserver, Trainer, Validation,
};
use std::path::PathBuf;

/// The run's settings.
#[derive(clap::Args)]
pub struct Args {
    /// Model variant: fast, large or tiny (a toy for tests).
    #[arg(long, default_value = "fast")]
    variant: String,
    /// Output folder (weights, the best validation's weights best.bpk, config, metrics.csv,
    /// checkpoint/).
    #[arg(long)]
    out: PathBuf,
    /// Training budget in minutes of wall time (across resumes).
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// Frames per step.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Likelihood importance omega.
    #[arg(long, default_value_t = 1.0)]
    omega: f64,
    /// Occupied-class weight alpha.
    #[arg(long, default_value_t = 0.5)]
    alpha: f64,
    /// Reparameterised samples L.
    #[arg(long, default_value_t = 25)]
    samples: usize,
    /// Learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Frames per epoch.
    #[arg(long, default_value_t = 400)]
    epoch_frames: usize,
    /// CPU backend: flex, or ndarray in a build with the ndarray feature.
    #[arg(long, default_value = "flex")]
    backend: String,
    /// Training stream seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Start from these weights (of the same variant) instead of a fresh initialisation
    /// (ignored when OUT/checkpoint exists, which resumes instead).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Labelled folders to train on (`simulate` or `label` output; repeat for several).
    #[arg(long)]
    data: Vec<PathBuf>,
    /// Fraction of the training frames drawn from `--data` (the rest simulated).
    #[arg(long, default_value_t = 1.0)]
    data_fraction: f64,
    /// How gradients are computed: cpu (written out for the CPU, the default) or
    /// autodiff (burn's, over the tensor path).
    #[arg(long, default_value = "cpu")]
    trainer: Trainer,
    /// The simulated frames' labels: paper (Table I's rule), map (every obstacle above the
    /// ground occupied: a model for maps) or map-silent (map, and free where neither the lidar
    /// nor the radar saw anything on a beam); see `label --rule`.
    #[arg(long, default_value = "paper")]
    label_rule: RuleKind,
    /// Simulated validation frames scored after each epoch (more: a steadier choice of the
    /// best weights, a longer validation).
    #[arg(long, default_value_t = 24)]
    validation_frames: usize,
}

/// Runs `train`.
pub fn run(a: &Args) -> Result<()> {
    let mut cfg = TrainConfig::new(radar_ism::model::IsmConfig::variant(&a.variant)?);
    cfg.minutes = a.minutes;
    cfg.batch = a.batch;
    cfg.loss = radar_ism::loss::LossConfig { samples: a.samples, alpha: a.alpha, omega: a.omega };
    cfg.learning_rate = a.lr;
    cfg.epoch_frames = a.epoch_frames;
    cfg.backend = a.backend.clone();
    cfg.seed = a.seed;
    cfg.init = a.init.clone();
    cfg.data = a.data.clone();
    cfg.data_fraction = a.data_fraction;
    cfg.trainer = a.trainer;
    cfg.sim.lidar.label_rule = a.label_rule;
    cfg.validation_frames = a.validation_frames;
    let mut bar = TrainBar::new(cfg.minutes * 60.0);
    let w = radar_ism::train::train_observed(&cfg, &a.out, &mut bar)?;
    bar.0.finish();
    radar_ism::note!(
        "weights written to {} (the best validation's: {}, when in best.json)",
        w.display(),
        a.out.join("best.bpk").display()
    );
    Ok(())
}

/// The run's budget as a bar (seconds of it spent), the last step's loss and frames/s beside
/// it; without a terminal the bar draws nothing and the run logs plain lines instead.
struct TrainBar(ProgressBar);

impl TrainBar {
    fn new(budget_s: f64) -> Self {
        let bar = ProgressBar::new(budget_s as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "train [{bar:30}] {elapsed_precise} of the budget, ETA {eta} {msg}",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        Self(bar)
    }
}

impl TrainObserver for TrainBar {
    fn step(&mut self, p: &StepProgress) {
        self.0.set_position(p.elapsed_s.min(p.budget_s) as u64);
        if self.0.is_hidden() {
            LogProgress.step(p);
        }
        self.0.set_message(p.message());
    }

    fn validated(&mut self, v: &Validation) {
        if self.0.is_hidden() { LogProgress.validated(v) } else { self.0.println(v.line()) }
    }
}
