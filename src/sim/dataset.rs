//! A data set of simulated drives: the [`Split`]s (each its own towns, `ood` the held-out
//! layout) and the [`Dataset`] that addresses any frame by `(split, seed, index)`.

use super::rng::mix;
use super::{Frame, SimConfig, Simulator, world};
use crate::error::{Error, Result};

/// Data-set splits; each draws its towns from its own seed stream, so towns are disjoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training towns.
    Train,
    /// Validation towns.
    Validation,
    /// Test towns.
    Test,
    /// Out-of-distribution test towns: their own seed stream and only
    /// [`world::TownStyle::Organic`], a layout never drawn for training.
    Ood,
}

impl std::str::FromStr for Split {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "train" => Ok(Split::Train),
            "validation" | "val" => Ok(Split::Validation),
            "test" => Ok(Split::Test),
            "ood" => Ok(Split::Ood),
            _ => Err(Error::param("split", "train, validation, test or ood", s)),
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::Ood => "ood",
        })
    }
}

/// A data set: frame `index` of `(split, seed)` is frame `index % frames_per_drive` of drive
/// `index / frames_per_drive`, whose town and route come from `(split, seed, drive)`.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Configuration of every drive.
    pub config: SimConfig,
    /// Which split.
    pub split: Split,
    /// The data set's seed.
    pub seed: u64,
}

impl Dataset {
    /// A data set (validated).
    pub fn new(config: SimConfig, split: Split, seed: u64) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, split, seed })
    }

    /// The seed of drive `drive`.
    pub fn drive_seed(&self, drive: usize) -> u64 {
        let split = match self.split {
            Split::Train => 0x7261_696e,
            Split::Validation => 0x7661_6c69,
            Split::Test => 0x7465_7374,
            Split::Ood => 0x6f6f_6421,
        };
        mix(mix(split ^ mix(self.seed)) ^ drive as u64)
    }

    /// The simulator of drive `drive`.
    pub fn drive(&self, drive: usize) -> Result<Simulator> {
        let mut config = self.config.clone();
        if self.split == Split::Ood {
            config.town.styles = vec![world::TownStyle::Organic];
        } else {
            // The held-out style never reaches training, validation or the in-distribution test.
            config.town.styles.retain(|s| *s != world::TownStyle::Organic);
            if config.town.styles.is_empty() {
                return Err(Error::param(
                    "town.styles",
                    "at least one style other than organic (kept for the ood split)",
                    "only organic",
                ));
            }
        }
        Simulator::new(config, self.drive_seed(drive))
    }

    /// Frame `index` (a deterministic function of split, seed and index).
    pub fn frame(&self, index: usize) -> Result<Frame> {
        let per = self.config.frames_per_drive;
        Ok(self.drive(index / per)?.frame(index % per))
    }
}
