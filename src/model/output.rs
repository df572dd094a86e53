//! What the network returns: the batched logit mean and standard deviation ([`IsmOutput`]) and
//! one frame's checked map of `mu`, `gamma` and `p` ([`IsmMap`]).

use crate::error::Error;
use crate::geometry::CartesianGrid;
use burn::tensor::Tensor;

/// The model's outputs.
#[derive(Debug, Clone)]
pub struct IsmOutput {
    /// Logit mean `mu`: `[batch, 1, height, width]`.
    pub mu: Tensor<4>,
    /// Logit standard deviation `gamma > 0`: `[batch, 1, height, width]`.
    pub gamma: Tensor<4>,
}

impl IsmOutput {
    /// The occupancy probability through the probit head, eq. (analytic_approx).
    pub fn probability(&self) -> Tensor<4> {
        crate::probit::analytic_tensor(self.mu.clone(), self.gamma.clone())
    }

    /// The batch's maps on the host, one per scan, on the model's Cartesian `grid`.
    pub fn to_maps(&self, grid: CartesianGrid) -> crate::Result<Vec<IsmMap>> {
        let host = |t: Tensor<4>| {
            t.into_data()
                .try_into_vec::<f32>()
                .map_err(|e| Error::Device(format!("reading the model's output: {e:?}")))
        };
        let (mu, gamma, p) =
            (host(self.mu.clone())?, host(self.gamma.clone())?, host(self.probability())?);
        let n = grid.len();
        if n == 0 || mu.len() % n != 0 {
            return Err(Error::Unsupported(format!(
                "the model's output ({} values) is not a batch of {} x {} maps",
                mu.len(),
                grid.height,
                grid.width
            )));
        }
        (0..mu.len() / n)
            .map(|k| {
                let part = |v: &[f32]| v[k * n..(k + 1) * n].to_vec();
                IsmMap::new(grid, part(&mu), part(&gamma), part(&p))
            })
            .collect()
    }
}

/// One scan's inverse-sensor-model map on the host: the logit's mean `mu` and standard
/// deviation `gamma` and the probit head's `p`, each one value per cell of `grid` (row-major,
/// row 0 ahead of the sensor). The sizes are checked once, here; past construction they
/// cannot disagree.
#[derive(Debug, Clone, PartialEq)]
pub struct IsmMap {
    grid: CartesianGrid,
    mu: Vec<f32>,
    gamma: Vec<f32>,
    p: Vec<f32>,
}

impl IsmMap {
    /// A map from its three planes, refusing wrong lengths, non-finite values, `gamma <= 0`
    /// and `p` outside `[0, 1]`.
    pub fn new(
        grid: CartesianGrid,
        mu: Vec<f32>,
        gamma: Vec<f32>,
        p: Vec<f32>,
    ) -> crate::Result<Self> {
        let shape = format!("{} x {} cells", grid.height, grid.width);
        for (name, v) in [("mu", &mu), ("gamma", &gamma), ("p", &p)] {
            crate::error::ensure_len(name, v.len(), grid.len(), &shape)?;
            crate::error::ensure_finite(name, v)?;
        }
        if let Some(k) = gamma.iter().position(|&g| g <= 0.0) {
            return Err(Error::data(format!("gamma[{k}] is {}, expected > 0", gamma[k])));
        }
        if let Some(k) = p.iter().position(|&v| !(0.0..=1.0).contains(&v)) {
            return Err(Error::data(format!("p[{k}] is {}, expected a value in [0, 1]", p[k])));
        }
        Ok(Self { grid, mu, gamma, p })
    }

    /// A map of probabilities alone (a classical detector's or the lidar's), `mu` their logit
    /// and `gamma` at the floor: certain wherever it speaks.
    pub fn from_probability(grid: CartesianGrid, p: Vec<f32>) -> crate::Result<Self> {
        let mu = p.iter().map(|&v| crate::probit::logit(v.clamp(1e-6, 1.0 - 1e-6))).collect();
        let gamma = vec![1e-3; p.len()];
        Self::new(grid, mu, gamma, p)
    }

    /// The grid.
    pub fn grid(&self) -> &CartesianGrid {
        &self.grid
    }

    /// `mu`, per cell.
    pub fn mu(&self) -> &[f32] {
        &self.mu
    }

    /// `gamma`, per cell.
    pub fn gamma(&self) -> &[f32] {
        &self.gamma
    }

    /// `p`, per cell.
    pub fn p(&self) -> &[f32] {
        &self.p
    }
}
