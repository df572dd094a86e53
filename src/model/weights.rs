//! Saving and loading an [`Ism`]'s weights: the bytes, their SHA-256 digest and the checks a
//! loaded record must pass (its architecture, finite parameters).

use super::{Ism, IsmConfig};
use crate::error::Error;
use burn::module::Module;
use burn::tensor::Device;

impl Ism {
    /// Serialises the weights (burnpack bytes).
    pub fn to_bytes(self) -> crate::Result<Vec<u8>> {
        let bytes = self
            .into_record()
            .into_bytes()
            .map_err(|e| Error::io_other("the weights record", e))?;
        Ok(bytes.to_vec())
    }

    /// Loads weights saved by [`Ism::to_bytes`] into a model of `config`, rejecting weights of
    /// another architecture or truncated files with an error that says so.
    /// [`Ism::from_bytes`] after checking the weights against the SHA-256 digest (hex) their
    /// index gives: one flipped byte in a tensor would otherwise load and move p silently.
    pub fn from_verified_bytes(
        config: &IsmConfig,
        bytes: &[u8],
        sha256: &str,
        device: &Device,
    ) -> crate::Result<Self> {
        check_weights_digest(bytes, sha256)?;
        Self::from_bytes(config, bytes, device)
    }

    /// Loads weights (a burnpack record) into the architecture of `config`, refusing weights
    /// that hold a NaN or an infinity (they would load and make every output NaN; inference
    /// would then blame the scan). The check reads the parameters back, which only a CPU
    /// device can do synchronously (WebGPU in wasm cannot), so for other devices the weights
    /// are loaded on the CPU first to be checked.
    pub fn from_bytes(config: &IsmConfig, bytes: &[u8], device: &Device) -> crate::Result<Self> {
        if bytes.is_empty() {
            return Err(Error::data("empty weights file"));
        }
        let cpu = crate::device::cpu();
        let on_cpu = crate::device::host_readable(device);
        let checked = Self::load_record(config, bytes, if on_cpu { device } else { &cpu })?;
        if let Some(what) = checked.first_non_finite_parameter() {
            return Err(Error::data(format!(
                "the weights ({} bytes) are not finite: {what} (a corrupt or diverged file)",
                bytes.len()
            )));
        }
        if on_cpu { Ok(checked) } else { Self::load_record(config, bytes, device) }
    }

    /// The burnpack record in `bytes` loaded into a model of `config` on `device`.
    fn load_record(config: &IsmConfig, bytes: &[u8], device: &Device) -> crate::Result<Self> {
        let model = config.init(device)?;
        let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(
            bytes.to_vec(),
        ))
        .map_err(|e| {
            Error::data(format!(
                "weights are not a readable burnpack record ({} bytes): {e}",
                bytes.len()
            ))
        })?;
        model.try_load_record(record).map_err(|e| {
            Error::Unsupported(format!(
                "weights do not fit the {} architecture {:?}/{:?}: {e}",
                config.name, config.encoder_channels, config.decoder_channels
            ))
        })
    }

    /// The first parameter holding a NaN or an infinity, named with its layer and count.
    fn first_non_finite_parameter(&self) -> Option<String> {
        let layers = self
            .encoder
            .iter()
            .enumerate()
            .map(|(i, c)| (format!("encoder layer {i}"), c))
            .chain(self.decoder.iter().enumerate().map(|(i, c)| (format!("decoder layer {i}"), c)))
            .chain(std::iter::once(("head".to_string(), &self.head)));
        for (layer, conv) in layers {
            let weight = conv.weight.val().into_data().try_into_vec::<f32>().ok()?;
            let bias = match &conv.bias {
                Some(b) => b.val().into_data().try_into_vec::<f32>().ok()?,
                None => Vec::new(),
            };
            for (part, values) in [("weight", weight), ("bias", bias)] {
                let bad = values.iter().filter(|v| !v.is_finite()).count();
                if let Some(first) = values.iter().find(|v| !v.is_finite()) {
                    return Some(format!(
                        "the {layer} {part} holds {bad} of {} values that are not finite (first: {first})",
                        values.len()
                    ));
                }
            }
        }
        None
    }
}

/// The SHA-256 digest of a weights file, lower-case hex (what `index.json` records as `sha256`).
pub fn weights_sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Checks weights against the digest their index records.
pub fn check_weights_digest(bytes: &[u8], sha256: &str) -> crate::Result<()> {
    if sha256.len() != 64 || !sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(Error::param("sha256", "64 hexadecimal digits", format!("{sha256:?}")));
    }
    let got = weights_sha256(bytes);
    if got != sha256.to_ascii_lowercase() {
        return Err(Error::data(format!(
            "the weights ({} bytes) have sha256 {got}, expected {} (a corrupt, truncated or different file)",
            bytes.len(),
            sha256.to_ascii_lowercase()
        )));
    }
    Ok(())
}
