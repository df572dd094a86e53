//! What a training run tells as it goes ([`TrainObserver`]: each step's [`StepProgress`], each
//! epoch's [`Validation`]), the plain log of it ([`LogProgress`]), and the window of steps
//! that each row of `metrics.csv` sums ([`Window`]).

use crate::model::grad::StepTimes;

/// How far a run is after a step, as its observer is told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepProgress {
    /// Steps done (across resumes).
    pub step: u64,
    /// Seconds of training done (across resumes).
    pub elapsed_s: f64,
    /// The run's budget in seconds ([`super::TrainConfig::minutes`]).
    pub budget_s: f64,
    /// Frames per second over the last steps.
    pub frames_per_s: f64,
    /// The step's loss: total, likelihood term, KL term (eq. (final_loss)).
    pub loss: [f64; 3],
}

impl StepProgress {
    /// Seconds of the budget left.
    pub fn eta_s(&self) -> f64 {
        (self.budget_s - self.elapsed_s).max(0.0)
    }

    /// The step in words: `step N loss L (lik A kl B) F frames/s`.
    pub fn message(&self) -> String {
        let [total, likelihood, kl] = self.loss;
        format!(
            "step {} loss {total:.4} (lik {likelihood:.4} kl {kl:.4}) {:.2} frames/s",
            self.step, self.frames_per_s
        )
    }
}

/// An epoch's validation, as its observer is told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validation {
    /// Epochs done.
    pub epoch: u64,
    /// Frames seen (across resumes).
    pub frames_seen: u64,
    /// Occupied IoU on the validation frames.
    pub occupied_iou: f64,
    /// Free IoU on the validation frames.
    pub free_iou: f64,
    /// Their mean.
    pub mean_iou: f64,
}

impl Validation {
    /// The validation in words, as a line of the run's log.
    pub fn line(&self) -> String {
        format!(
            "epoch {} ({} frames): validation IoU occupied {:.3} free {:.3} mean {:.3}",
            self.epoch, self.frames_seen, self.occupied_iou, self.free_iou, self.mean_iou
        )
    }
}

/// What a training run tells as it goes: after every step and every validation.
pub trait TrainObserver {
    /// After each step.
    fn step(&mut self, progress: &StepProgress);
    /// After each epoch's validation.
    fn validated(&mut self, validation: &Validation);
}

/// Plain lines on standard error: every tenth step and each validation (what [`super::train`] logs).
#[derive(Debug, Clone, Copy, Default)]
pub struct LogProgress;

impl TrainObserver for LogProgress {
    fn step(&mut self, p: &StepProgress) {
        if p.step.is_multiple_of(10) {
            crate::note!(
                "[{:.1} min, ETA {:.1} min] {}",
                p.elapsed_s / 60.0,
                p.eta_s() / 60.0,
                p.message()
            );
        }
    }

    fn validated(&mut self, v: &Validation) {
        crate::note!("{}", v.line());
    }
}

/// The steps since the metrics' last row: their losses summed, frames and seconds.
#[derive(Default)]
pub(super) struct Window {
    pub(super) steps: u32,
    pub(super) loss: [f64; 3],
    pub(super) frames: usize,
    pub(super) seconds: f64,
    pub(super) data_s: f64,
    pub(super) times: StepTimes,
    pub(super) optimiser_s: f64,
}

impl Window {
    pub(super) fn add(
        &mut self,
        loss: [f64; 3],
        frames: usize,
        step_s: f64,
        data_s: f64,
        times: StepTimes,
        optimiser_s: f64,
    ) {
        self.steps += 1;
        for (a, b) in self.loss.iter_mut().zip(loss) {
            *a += b;
        }
        self.frames += frames;
        self.seconds += step_s;
        self.data_s += data_s;
        self.times.forward_s += times.forward_s;
        self.times.loss_s += times.loss_s;
        self.times.backward_s += times.backward_s;
        self.optimiser_s += optimiser_s;
    }

    /// Frames per second over the window's steps, data, optimiser and all.
    pub(super) fn frames_per_s(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}
