//! The shipped models (`www/models/index.json`: name, weights, config, omega, training summary,
//! test metrics): the one rule that finds a model in the index ([`Index::parse`],
//! [`Index::variant`], also the wasm build's `modelInIndex` for the Node CLI and the demo's
//! worker), and natively the models loaded, checked against their digests, and inference with
//! them. Scoring them over a split is [`crate::scoring`]'s.

use crate::error::{Error, Result};
#[cfg(not(target_arch = "wasm32"))]
use crate::geometry::PolarScan;
#[cfg(not(target_arch = "wasm32"))]
use crate::model::{Ism, IsmConfig, IsmMap, scans_to_tensor};
#[cfg(not(target_arch = "wasm32"))]
use crate::sim::Frame;
#[cfg(not(target_arch = "wasm32"))]
use burn::tensor::Device;
#[cfg(not(target_arch = "wasm32"))]
use std::path::{Path, PathBuf};

/// One entry of `index.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Variant {
    /// Variant name (`fast`, `omega10`, ...).
    pub name: String,
    /// Weights file, relative to the index.
    pub weights: String,
    /// Architecture file, relative to the index.
    pub config: String,
    /// The omega it was trained with.
    pub omega: f64,
    /// SHA-256 of the weights file (hex), checked on every load.
    pub sha256: String,
    /// How its maps are fused unless told otherwise (the map commands, the demo's map panel);
    /// absent: plain fusion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_fusion: Option<crate::mapping::FusionRule>,
    /// Free-form training summary.
    #[serde(default)]
    pub training: serde_json::Value,
    /// Free-form test metrics.
    #[serde(default)]
    pub test: serde_json::Value,
}

/// `index.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Index {
    /// The variant behind the method id `deep-ism`.
    pub default: String,
    /// The variant the map commands use when none is named (`radar-ism map`, `map-eval`, the
    /// demo's map panel): one trained for maps ([`crate::labels::RuleKind::Map`]); absent, the
    /// default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub maps: Option<String>,
    /// All variants.
    pub variants: Vec<Variant>,
}

#[cfg(not(target_arch = "wasm32"))]
/// The shipped models.
#[derive(Debug, Clone)]
pub struct Zoo {
    dir: PathBuf,
    /// The index.
    pub index: Index,
}

#[cfg(not(target_arch = "wasm32"))]
/// A loaded deep model.
#[derive(Debug)]
pub struct DeepModel {
    /// Method id (`deep-ism` or `deep-ism:NAME`).
    pub id: String,
    /// The network.
    pub model: Ism,
    /// Its device.
    pub device: Device,
}

#[cfg(not(target_arch = "wasm32"))]
/// Where the shipped models' index is looked for when none is named: `$RADAR_ISM_MODELS` (the
/// index, or the folder holding it), else
/// `www/models/index.json` under the working directory, else the one in the source tree this
/// binary was built from, so that `radar-ism infer` works from any directory.
pub fn default_index() -> PathBuf {
    match std::env::var_os("RADAR_ISM_MODELS") {
        Some(p) => PathBuf::from(p),
        None => shipped("www/models/index.json"),
    }
}

#[cfg(not(target_arch = "wasm32"))]
/// A file or folder that ships with the repository (`www/samples/...`, `results/...`), by its
/// path in the repository: under the working directory if it is there, else in the source tree
/// this binary was built from, so that defaults work from any directory.
pub fn shipped(relative: &str) -> PathBuf {
    let here = PathBuf::from(relative);
    if here.exists() {
        return here;
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join(relative);
    if built.exists() { built } else { here }
}

impl Index {
    /// Parses an index's text, `what` naming it in errors (its path), and checks the variants'
    /// names and map fusion rules.
    pub fn parse(text: &[u8], what: &str) -> Result<Self> {
        let index: Index =
            serde_json::from_slice(text).map_err(|e| Error::data(format!("{what}: {e}")))?;
        // Names become parts of file names (`real-eval` writes `deep-ism:NAME_SCAN.png`).
        let plain = |n: &str| {
            !n.is_empty()
                && n.len() <= 64
                && !n.starts_with('.')
                && n.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        };
        if let Some(v) = index.variants.iter().find(|v| !plain(&v.name)) {
            return Err(Error::data(format!(
                "{what}: variant name {:?}: expected 1 to 64 letters, digits, '.', '_' or '-', not starting with '.'",
                v.name
            )));
        }
        for v in &index.variants {
            if let Some(rule) = v.map_fusion {
                rule.apply(crate::mapping::MapperConfig::default())
                    .map_err(|e| Error::data(format!("{what}: {}'s map_fusion: {e}", v.name)))?;
            }
        }
        Ok(index)
    }

    /// The method id of a variant: `deep-ism` for the default, else `deep-ism:NAME`.
    pub fn method_id(&self, name: &str) -> String {
        if name == self.default { "deep-ism".to_string() } else { format!("deep-ism:{name}") }
    }

    /// Method ids of the variants: the default as `deep-ism`, others as `deep-ism:NAME`.
    pub fn method_ids(&self) -> Vec<String> {
        self.variants.iter().map(|v| self.method_id(&v.name)).collect()
    }

    /// The method id of the model the map commands use when none is named: `deep-ism:NAME` of
    /// the index's `maps` variant, else `deep-ism`.
    pub fn map_method_id(&self) -> String {
        self.method_id(self.maps.as_deref().unwrap_or(&self.default))
    }

    /// The variant `--model` names: a method id (`deep-ism`, `deep-ism:NAME`) or a variant's
    /// bare name (`NAME`, as the Node CLI and the demo's `?model=` take it).
    pub fn variant(&self, id: &str) -> Result<&Variant> {
        let name = match id.strip_prefix("deep-ism") {
            Some("") => self.default.as_str(),
            Some(rest) if rest.starts_with(':') => &rest[1..],
            _ if self.variants.iter().any(|v| v.name == id) => id,
            _ => {
                return Err(Error::param(
                    "model",
                    format!("deep-ism or deep-ism:NAME, one of {:?}", self.method_ids()),
                    id,
                ));
            }
        };
        self.variants.iter().find(|v| v.name == name).ok_or_else(|| {
            Error::param(
                "model",
                format!("one of {:?}", self.variants.iter().map(|v| &v.name).collect::<Vec<_>>()),
                name,
            )
        })
    }
}

#[cfg(not(target_arch = "wasm32"))]
impl Zoo {
    /// Reads an index file.
    pub fn load(path: &Path) -> Result<Self> {
        // A folder of models (`$RADAR_ISM_MODELS=www/models`) means the index inside it.
        let inside;
        let path = if path.is_dir() {
            inside = path.join("index.json");
            &inside
        } else {
            path
        };
        let index = Index::parse(&crate::error::read_file(path)?, &path.display().to_string())?;
        Ok(Self { dir: path.parent().unwrap_or(Path::new(".")).to_path_buf(), index })
    }

    /// Method ids of the shipped variants: the default as `deep-ism`, others as `deep-ism:NAME`.
    pub fn method_ids(&self) -> Vec<String> {
        self.index.method_ids()
    }

    /// The method id of the model the map commands use when none is named: `deep-ism:NAME` of
    /// the index's `maps` variant, else `deep-ism`.
    pub fn map_method_id(&self) -> String {
        self.index.map_method_id()
    }

    /// The variant behind a method id (`deep-ism`, `deep-ism:NAME`) or a bare variant name.
    pub fn variant(&self, id: &str) -> Result<&Variant> {
        self.index.variant(id)
    }

    /// How the maps of the model behind a method id are fused unless told otherwise (its
    /// `map_fusion`; plain fusion where it gives none).
    pub fn map_fusion(&self, id: &str) -> Result<crate::mapping::FusionRule> {
        Ok(self.variant(id)?.map_fusion.unwrap_or_default())
    }

    /// Loads the model behind a method id on the flex CPU device.
    pub fn model(&self, id: &str) -> Result<DeepModel> {
        let v = self.variant(id)?;
        let config_path = self.dir.join(&v.config);
        let config = IsmConfig::load(&config_path.to_string_lossy())?;
        let device = crate::device::cpu();
        let weights_path = self.dir.join(&v.weights);
        let model = Ism::from_verified_bytes(
            &config,
            &crate::error::read_file(&weights_path)?,
            &v.sha256,
            &device,
        )
        .map_err(|e| Error::data(format!("{}: {e}", weights_path.display())))?;
        // A bare NAME is named by its method id; a method id as given (`deep-ism:fast`, the
        // default by name, keeps its spelling in reports and file names).
        let id =
            if id.starts_with("deep-ism") { id.to_string() } else { self.index.method_id(&v.name) };
        Ok(DeepModel { id, model, device })
    }
}

#[cfg(not(target_arch = "wasm32"))]
/// Runs a deep model on frames (batches of 4).
pub fn infer(m: &DeepModel, frames: &[Frame]) -> Result<Vec<IsmMap>> {
    let scans: Vec<&PolarScan> = frames.iter().map(|f| &f.scan).collect();
    infer_scans(m, &scans)
}

#[cfg(not(target_arch = "wasm32"))]
/// Runs a deep model on scans on its polar grid, in batches of 4: real
/// scans after [`crate::navtech::NavtechScan::to_polar_grid`], or simulated ones.
pub fn infer_scans(m: &DeepModel, all: &[&PolarScan]) -> Result<Vec<IsmMap>> {
    let cfg = m.model.config();
    let mut out = Vec::with_capacity(all.len());
    for chunk in all.chunks(4) {
        let o = m.model.forward(scans_to_tensor(chunk, cfg, &m.device)?);
        out.extend(o.to_maps(cfg.cartesian)?);
    }
    Ok(out)
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests {
    use super::*;

    fn index_with(map_fusion: &str) -> Result<Zoo> {
        let dir = std::env::temp_dir().join(format!("radar-ism-zoo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("index-{}.json", map_fusion.len()));
        let text = format!(
            r#"{{"default": "a", "maps": "b", "variants": [
                {{"name": "a", "weights": "a.bpk", "config": "a.json", "omega": 1, "sha256": ""}},
                {{"name": "b", "weights": "b.bpk", "config": "b.json", "omega": 1, "sha256": "",
                  "map_fusion": {map_fusion}}}]}}"#
        );
        std::fs::write(&path, text).unwrap();
        Zoo::load(&path)
    }

    #[test]
    fn a_models_map_fusion_is_read_checked_and_plain_where_absent() {
        let zoo = index_with(r#"{"hit_p": 0.65, "free_margin_m": 0.6, "gamma_max": 0.9}"#).unwrap();
        assert_eq!(zoo.map_method_id(), "deep-ism:b");
        let rule = zoo.map_fusion("deep-ism:b").unwrap();
        assert_eq!(
            rule,
            crate::mapping::FusionRule {
                gamma_max: Some(0.9),
                hit_p: Some(0.65),
                free_margin_m: 0.6,
                occlusion_p: None,
            }
        );
        assert_eq!(zoo.map_fusion("deep-ism").unwrap(), Default::default());
        assert!(zoo.map_fusion("deep-ism:c").is_err());
        // A margin with no hit p, a hit p that is no hit, a misspelt field: the index's fault,
        // said when it is loaded.
        for bad in [r#"{"free_margin_m": 0.6}"#, r#"{"hit_p": 0.4}"#, r#"{"hitP": 0.65}"#] {
            let e = index_with(bad).unwrap_err().to_string();
            assert!(e.contains("index-"), "{bad}: {e}");
        }
    }
}
