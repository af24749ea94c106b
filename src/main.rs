//! `scanforge`: the service (`serve`), the pipeline without a server (`run`), and tools
//! (`inspect`, `sample`). Thin: each subcommand calls into the workspace's crates.

mod progress_bar;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "scanforge", version, about = "LiDAR scan archives in; fused clouds, meshes and metrics out")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP service with its web page and in-process workers.
    Serve {
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: SocketAddr,
        #[arg(long, default_value = "./data")]
        data_dir: PathBuf,
        /// Jobs run at once in this process (0: accept uploads but run nothing).
        #[arg(long, default_value_t = 1)]
        workers: usize,
        /// Queue the built-in two-station sample when there are no jobs yet.
        #[arg(long)]
        sample: bool,
        /// Largest upload accepted, in bytes.
        #[arg(long, default_value_t = 8 << 30)]
        max_upload_bytes: u64,
    },
    /// Run the pipeline on an archive and write the artifacts to a directory.
    Run {
        archive: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// A JSON pipeline configuration (see GET /api/v1/stages).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Describe what is inside an archive or a cloud file.
    Inspect {
        file: PathBuf,
        /// Print the full description as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write the built-in sample archive (a furnished room scanned from two stations).
    Sample {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,tower_http=warn,sqlx=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Serve { addr, data_dir, workers, sample, max_upload_bytes } => {
            let limits = scanforge_server::ServerLimits { max_upload_bytes, ..Default::default() };
            let options = scanforge_server::ServeOptions { addr, data_dir, workers, sample, limits };
            tokio::runtime::Builder::new_multi_thread().enable_all().build()?.block_on(scanforge_server::serve(options))
        }
        Command::Run { archive, out, config } => run_archive(&archive, &out, config.as_deref()),
        Command::Inspect { file, json } => {
            let inspection = scanforge_formats::inspect::inspect(&file, &scanforge_formats::Limits::default())
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&inspection)?);
            } else {
                println!(
                    "{} ({}): {} points in {} station(s)",
                    file.display(),
                    inspection.kind,
                    inspection.points,
                    inspection.stations.len()
                );
                for s in &inspection.stations {
                    println!(
                        "  {}: {} points, attributes {}, {} image(s)",
                        s.id,
                        s.points,
                        s.attributes.join(" "),
                        s.images.len()
                    );
                }
            }
            Ok(())
        }
        Command::Sample { out, seed } => {
            let bytes = scanforge_sim::sample::two_station_room_archive(seed)?;
            std::fs::write(&out, bytes).with_context(|| format!("writing {}", out.display()))?;
            println!("{}", out.display());
            Ok(())
        }
    }
}

fn run_archive(archive: &std::path::Path, out: &std::path::Path, config: Option<&std::path::Path>) -> Result<()> {
    let config: serde_json::Value = match config {
        None => serde_json::json!({}),
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?
        }
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let progress = progress_bar::CliProgress::new(&scanforge_worker::runner::stage_names());
    let result =
        scanforge_worker::runner::run_archive(archive, &config, out, &scanforge_formats::Limits::default(), &progress);
    progress.finish();
    let metrics = result.map_err(|e| anyhow::anyhow!("{e}"))?;
    let points = metrics.stages.last().map(|s| s.points_out).unwrap_or(0);
    let accuracy = metrics
        .ground_truth
        .as_ref()
        .map(|g| format!(", median distance to ground truth {:.2} mm", g.median_distance_m * 1000.0))
        .unwrap_or_default();
    println!(
        "fused {points} points from {} stations ({} input points) in {:.2} s{accuracy} → {}",
        metrics.input.stations,
        metrics.input.points,
        metrics.total_seconds,
        out.join("fused.ply").display()
    );
    Ok(())
}
