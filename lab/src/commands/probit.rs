//! `radar-ism-lab probit`: the occupancy probability of a latent logit N(mu, gamma^2) three
//! ways (the analytic approximation, Monte-Carlo, quadrature), each against the true integral.

use radar_ism::{Result, probit};
use radar_ism_cli::report;

/// Which logit.
#[derive(clap::Args)]
pub struct Args {
    /// Mean logit.
    #[arg(long, allow_hyphen_values = true)]
    mu: f64,
    /// Standard deviation of the logit (>= 0).
    #[arg(long, allow_hyphen_values = true)]
    gamma: f64,
    /// Monte-Carlo samples.
    #[arg(long, default_value_t = 1_000_000)]
    samples: usize,
    /// Seed of the Monte-Carlo draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Runs `probit`.
pub fn run(a: &Args) -> Result<()> {
    let (mu, gamma, samples, seed) = (a.mu, a.gamma, a.samples, a.seed);
    let q = probit::quadrature(mu, gamma)?;
    let an = probit::analytic(mu, gamma);
    let mc = probit::monte_carlo(mu, gamma, samples, seed)?;
    report!("mu = {mu}, gamma = {gamma}");
    report!("analytic   sigmoid(mu / sqrt(1 + pi gamma^2 / 8)) = {an:.6}  (error {:+.2e})", an - q);
    report!(
        "monte-carlo ({samples} samples, seed {seed})       = {mc:.6}  (error {:+.2e})",
        mc - q
    );
    report!("quadrature (true integral)                        = {q:.6}");
    Ok(())
}
