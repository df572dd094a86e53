use clap::{Parser, Subcommand};
use radar_ism::probit;
use std::process::ExitCode;

/// Deep inverse sensor model for scanning radar (Weston et al., ICRA 2019).
#[derive(Parser)]
#[command(name = "radar-ism", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Occupancy probability of a latent logit N(mu, gamma^2): analytic, Monte-Carlo, quadrature.
    Probit {
        /// Mean logit.
        #[arg(long, allow_hyphen_values = true)]
        mu: f64,
        /// Standard deviation of the logit (>= 0).
        #[arg(long)]
        gamma: f64,
        /// Monte-Carlo samples.
        #[arg(long, default_value_t = 1_000_000)]
        samples: usize,
        /// Seed of the Monte-Carlo draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

fn run(cli: Cli) -> radar_ism::Result<()> {
    match cli.command {
        Command::Probit { mu, gamma, samples, seed } => {
            let q = probit::quadrature(mu, gamma)?;
            let a = probit::analytic(mu, gamma);
            let mc = probit::monte_carlo(mu, gamma, samples, seed)?;
            println!("mu = {mu}, gamma = {gamma}");
            println!("analytic   sigmoid(mu / sqrt(1 + pi gamma^2 / 8)) = {a:.6}  (error {:+.2e})", a - q);
            println!("monte-carlo ({samples} samples, seed {seed})       = {mc:.6}  (error {:+.2e})", mc - q);
            println!("quadrature (true integral)                        = {q:.6}");
        }
    }
    Ok(())
}

pub fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
