//! `scanforge`: the service (`serve`), the pipeline without a server (`run`), and tools
//! (`inspect`, `sample`). Thin: each subcommand calls into the workspace's crates.

mod bench_dedupe;
mod bench_upsample;
mod progress_bar;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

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
        /// `required`: every request needs a bearer token; `off`: no tokens (loopback only);
        /// `auto`: off on loopback, required elsewhere.
        #[arg(long, value_enum, default_value_t = Auth::Auto)]
        auth: Auth,
        /// Largest upload accepted, in bytes.
        #[arg(long, default_value_t = 8 << 30)]
        max_upload_bytes: u64,
        /// Refuse uploads (507) when the data directory's disk would keep less free than this.
        #[arg(long, default_value_t = 1 << 30)]
        min_free_bytes: u64,
        /// Attempts per job before it fails for good (machine errors only; data errors fail at once).
        #[arg(long, default_value_t = 3)]
        max_attempts: u32,
        /// Finished jobs and their files are deleted this long after they ended.
        #[arg(long, default_value = "30days", value_parser = humantime::parse_duration)]
        retention: Duration,
        /// The viser web client to serve at /viewer/{job_id}/ (fetched by scripts/fetch-viser-client).
        #[arg(long, default_value = scanforge_server::DEFAULT_VISER_CLIENT)]
        viser_client: PathBuf,
        /// Resumable uploads not touched for this long are deleted.
        #[arg(long, default_value = "24h", value_parser = humantime::parse_duration)]
        upload_expiry: Duration,
        #[command(flatten)]
        run: WorkerArgs,
        #[command(flatten)]
        hooks: WebhookArgs,
    },
    /// Run workers only, sharing a data directory (and its database) with a server.
    Worker {
        #[arg(long, default_value = "./data")]
        data_dir: PathBuf,
        /// Jobs run at once in this process.
        #[arg(long, default_value_t = 1)]
        workers: usize,
        #[command(flatten)]
        run: WorkerArgs,
        #[command(flatten)]
        hooks: WebhookArgs,
    },
    /// Manage API tokens.
    Token {
        #[command(subcommand)]
        action: TokenAction,
        #[arg(long, default_value = "./data", global = true)]
        data_dir: PathBuf,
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
    /// Benchmarks: `bench read FILE…` times reading clouds (points per second, median of runs).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Simulate a survey: a procedural indoor scene scanned by the height-adjustable rig
    /// (Li et al. §3.2); writes a scan archive with ground truth and prints a JSON summary.
    Simulate {
        #[arg(long, default_value = "office")]
        scene: scanforge_sim::scenes::SceneKind,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Rays per station (the scanner's resolution follows).
        #[arg(long, default_value_t = 200_000)]
        points_per_station: usize,
        /// `paper` (360° × 270°), or a spinning `vlp16`, `hdl32`, `hdl64`.
        #[arg(long, default_value = "paper")]
        lidar: String,
        /// Vertical field of view "MIN,MAX" in degrees of elevation, overriding the preset's.
        #[arg(long, allow_hyphen_values = true)]
        v_fov_deg: Option<String>,
        /// `fixed` (1.90 m) or `adaptive` (extra lowered and raised acquisitions at convex parts).
        #[arg(long, default_value = "fixed")]
        heights: String,
        /// The adaptive rule's reference distance, mm (§3.2: 10).
        #[arg(long, default_value_t = 10.0)]
        reference_mm: f64,
        /// Range noise, mm (1 σ).
        #[arg(long, default_value_t = 3.0)]
        noise_mm: f64,
        /// Pose drift per station, "DEGREES,METRES" (random walk in yaw and position).
        #[arg(long)]
        pose_drift: Option<String>,
        /// Equirectangular panoramas per station, "WxH".
        #[arg(long)]
        panoramas: Option<String>,
        /// `auto` (the scene's own path) or a JSON file of floor waypoints `[[x, y], …]` in metres.
        #[arg(long, default_value = "auto")]
        path: String,
        /// Distance between stations along the path, m.
        #[arg(long, default_value_t = 2.0)]
        spacing_m: f64,
        /// Integrity threshold τ, mm.
        #[arg(long, default_value_t = 10.0)]
        tau_mm: f64,
    },
    /// A KITTI frame directory (`velodyne.bin`, `image_2.png`, `calib.txt`) as a scan archive;
    /// with `--keep-every K > 1` only every K-th laser ring is the input (or, with `--keep-share F`,
    /// a random share of the points) and the others are the held-out ground truth the upsampling is
    /// scored against (Wang et al. §4).
    Kitti {
        frame: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 4)]
        keep_every: u16,
        /// Keep this random share of the points instead of whole rings (e.g. 0.1, the paper's 10 %).
        #[arg(long, conflicts_with = "keep_every")]
        keep_share: Option<f64>,
    },
    /// Write the built-in sample archive (a furnished room scanned from two stations).
    Sample {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Auth {
    Auto,
    Required,
    Off,
}

#[derive(clap::Args)]
struct WorkerArgs {
    /// Bytes one job's archive may decompress to in all: the bound on a job's input memory
    /// (a cloud is read whole; its decoded points take about 1.3× its PLY size).
    #[arg(long, default_value_t = scanforge_formats::Limits::default().max_total_bytes)]
    max_archive_bytes: u64,
    /// On shutdown, how long a running job may go on before it is cancelled and released.
    #[arg(long, default_value = "10s", value_parser = humantime::parse_duration)]
    shutdown_grace: Duration,
    /// A running job's lease: a worker that stops heartbeating for this long loses its job to
    /// another worker.
    #[arg(long, default_value = "30s", value_parser = humantime::parse_duration)]
    lease: Duration,
    /// Threads each job may use (its own rayon pool).
    #[arg(long, default_value_t = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2))]
    threads_per_job: usize,
}

#[derive(clap::Args)]
struct WebhookArgs {
    /// Key of the `X-Scanforge-Signature` HMAC on webhook deliveries.
    #[arg(long, env = "SCANFORGE_WEBHOOK_SECRET", hide_env_values = true)]
    webhook_secret: Option<String>,
    /// A webhook called for every job, besides each job's own `webhook_url`.
    #[arg(long)]
    webhook_url: Option<String>,
    /// Allow webhook targets on private and link-local addresses (loopback is always allowed).
    #[arg(long)]
    allow_private_webhooks: bool,
}

impl WebhookArgs {
    fn config(self) -> scanforge_worker::webhook::WebhookConfig {
        scanforge_worker::webhook::WebhookConfig {
            secret: self.webhook_secret,
            server_url: self.webhook_url,
            allow_private: self.allow_private_webhooks,
            ..Default::default()
        }
    }
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Read each file (disk to decoded cloud) `--repeat` times and print the median.
    Read {
        files: Vec<PathBuf>,
        #[arg(long, default_value_t = 7)]
        repeat: usize,
    },
    /// Overlap redundancy elimination on an archive (after the pipeline's world transform and
    /// thinning), and voxel averaging of the same merged cloud; `--merged-out` writes that cloud
    /// as PLY for `scripts/bench-dedupe.py`.
    Dedupe {
        archive: PathBuf,
        #[arg(long, default_value_t = 7)]
        repeat: usize,
        #[arg(long)]
        merged_out: Option<PathBuf>,
    },
    /// Upsampling (Wang et al.) on every image of an archive, `--repeat` times per method:
    /// median seconds, dense points and, with held-out points, the Table 1 columns.
    Upsample {
        archive: PathBuf,
        #[arg(long, default_value_t = 7)]
        repeat: usize,
        /// A JSON `upsample` section to run with (e.g. '{"visibility_k": 2}').
        #[arg(long)]
        params: Option<String>,
    },
    /// Cast `--rays` rays from the centre of a simulated scene on all cores; writes the scene
    /// mesh (`--mesh-out`) and the rays (`--rays-out`, float32 ox oy oz dx dy dz) for a peer.
    Raycast {
        #[arg(long, default_value = "warehouse")]
        scene: scanforge_sim::scenes::SceneKind,
        #[arg(long, default_value_t = 2_000_000)]
        rays: usize,
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        #[arg(long)]
        mesh_out: Option<PathBuf>,
        #[arg(long)]
        rays_out: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum TokenAction {
    /// Create a token for a tenant; the token is printed alone on the last line (shown once).
    Create {
        #[arg(long)]
        tenant: String,
        #[arg(long, default_value = "")]
        name: String,
    },
    /// List tokens (ids, tenants, names; never the secrets).
    List,
    /// Revoke a token by id.
    Revoke { id: String },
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
        Command::Serve {
            addr,
            data_dir,
            workers,
            sample,
            auth,
            max_upload_bytes,
            min_free_bytes,
            max_attempts,
            retention,
            upload_expiry,
            viser_client,
            run,
            hooks,
        } => {
            let auth = match auth {
                Auth::Required => scanforge_server::AuthMode::Required,
                Auth::Off => scanforge_server::AuthMode::Off,
                Auth::Auto if addr.ip().is_loopback() => scanforge_server::AuthMode::Off,
                Auth::Auto => scanforge_server::AuthMode::Required,
            };
            let archive = scanforge_formats::Limits { max_total_bytes: run.max_archive_bytes, ..Default::default() };
            let limits = scanforge_server::ServerLimits {
                max_upload_bytes,
                min_free_bytes,
                max_attempts,
                archive,
                ..Default::default()
            };
            let options = scanforge_server::ServeOptions {
                addr,
                data_dir,
                workers,
                sample,
                limits,
                auth,
                webhooks: hooks.config(),
                retention,
                upload_expiry,
                shutdown_grace: run.shutdown_grace,
                threads_per_job: run.threads_per_job,
                lease: run.lease,
                viser_client,
            };
            runtime()?.block_on(scanforge_server::serve(options))
        }
        Command::Worker { data_dir, workers, run, hooks } => {
            let config = scanforge_worker::pool::WorkerConfig {
                workers,
                limits: scanforge_formats::Limits { max_total_bytes: run.max_archive_bytes, ..Default::default() },
                lease: run.lease,
                shutdown_grace: run.shutdown_grace,
                threads_per_job: run.threads_per_job,
                ..Default::default()
            };
            runtime()?.block_on(scanforge_server::run_worker(&data_dir, config, hooks.config()))
        }
        Command::Token { action, data_dir } => runtime()?.block_on(token(action, &data_dir)),
        Command::Bench { what: BenchWhat::Read { files, repeat } } => bench_read(&files, repeat),
        Command::Bench { what: BenchWhat::Dedupe { archive, repeat, merged_out } } => {
            bench_dedupe::bench_dedupe(&archive, repeat, merged_out.as_deref())
        }
        Command::Bench { what: BenchWhat::Upsample { archive, repeat, params } } => {
            bench_upsample::bench_upsample(&archive, repeat, params.as_deref())
        }
        Command::Kitti { frame, out, keep_every, keep_share } => {
            let hold =
                keep_share.map_or(scanforge_formats::Hold::EveryRing(keep_every), scanforge_formats::Hold::Share);
            let bytes = scanforge_formats::kitti_archive(&frame, hold)
                .map_err(|e| anyhow::anyhow!("{}: {e}", frame.display()))?;
            std::fs::write(&out, bytes).with_context(|| format!("writing {}", out.display()))?;
            println!("{}", out.display());
            Ok(())
        }
        Command::Bench { what: BenchWhat::Raycast { scene, rays, repeat, mesh_out, rays_out } } => {
            bench_raycast(scene, rays, repeat, mesh_out.as_deref(), rays_out.as_deref())
        }
        Command::Simulate {
            scene,
            out,
            seed,
            points_per_station,
            lidar,
            heights,
            reference_mm,
            noise_mm,
            pose_drift,
            panoramas,
            spacing_m,
            tau_mm,
            path,
            v_fov_deg,
        } => {
            use scanforge_sim::rig::{Heights, Lidar};
            let mut o = scanforge_sim::simulate::Options::new(scene);
            o.seed = seed;
            o.lidar = match lidar.as_str() {
                "paper" => Lidar::paper(points_per_station),
                "vlp16" => Lidar::rings(16, points_per_station),
                "hdl32" => Lidar::rings(32, points_per_station),
                "hdl64" => Lidar::rings(64, points_per_station),
                other => anyhow::bail!("unknown lidar {other:?}; expected paper, vlp16, hdl32 or hdl64"),
            };
            o.lidar.noise_m = noise_mm / 1000.0;
            if let Some(fov) = v_fov_deg {
                let (lo, hi) = fov.split_once(',').ok_or_else(|| anyhow::anyhow!("--v-fov-deg takes MIN,MAX"))?;
                let (lo, hi): (f64, f64) = (lo.trim().parse()?, hi.trim().parse()?);
                if !(-90.0..=90.0).contains(&lo) || !(-90.0..=90.0).contains(&hi) || lo >= hi {
                    anyhow::bail!("--v-fov-deg {fov}: expected MIN < MAX within -90..90");
                }
                (o.lidar.v_min_deg, o.lidar.v_max_deg) = (lo, hi);
            }
            o.heights = match heights.as_str() {
                "fixed" => Heights::Fixed,
                "adaptive" => Heights::Adaptive,
                other => anyhow::bail!("--heights {other:?}; expected fixed or adaptive"),
            };
            o.reference_m = reference_mm / 1000.0;
            o.spacing_m = spacing_m;
            if path != "auto" {
                let text = std::fs::read_to_string(&path).with_context(|| format!("reading the path file {path}"))?;
                let points: Vec<[f64; 2]> = serde_json::from_str(&text)
                    .with_context(|| format!("{path}: expected a JSON list of [x, y] waypoints"))?;
                if points.len() < 2 {
                    anyhow::bail!("{path}: a path needs at least two waypoints");
                }
                o.path = Some(points);
            }
            o.tau_m = tau_mm / 1000.0;
            if let Some(d) = pose_drift {
                let (deg, m) = d.split_once(',').ok_or_else(|| anyhow::anyhow!("--pose-drift takes DEGREES,METRES"))?;
                (o.drift_deg, o.drift_m) = (deg.trim().parse()?, m.trim().parse()?);
            }
            if let Some(p) = panoramas {
                let (w, h) =
                    p.split_once('x').ok_or_else(|| anyhow::anyhow!("--panoramas takes WxH, e.g. 1024x512"))?;
                o.panorama = Some((w.parse()?, h.parse()?));
            }
            let (bytes, summary) = scanforge_sim::simulate::simulate(&o)?;
            std::fs::write(&out, bytes).with_context(|| format!("writing {}", out.display()))?;
            println!("{}", serde_json::to_string_pretty(&summary)?);
            Ok(())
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

/// Disk to decoded cloud, as a user's tool would: median seconds and points per second.
fn bench_read(files: &[PathBuf], repeat: usize) -> Result<()> {
    let limits = scanforge_formats::Limits::default();
    for file in files {
        let name = file.to_string_lossy();
        let mut seconds = Vec::with_capacity(repeat);
        let mut points = 0;
        for _ in 0..repeat.max(1) {
            let started = std::time::Instant::now();
            let bytes = std::fs::read(file).with_context(|| format!("reading {name}"))?;
            let (cloud, _) = scanforge_formats::read_cloud_file(&bytes, &name, &limits)
                .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
            seconds.push(started.elapsed().as_secs_f64());
            points = cloud.len();
        }
        seconds.sort_by(f64::total_cmp);
        let median = seconds[seconds.len() / 2];
        println!(
            "{{\"file\": {:?}, \"points\": {points}, \"median_s\": {median:.6}, \"points_per_s\": {:.0}}}",
            file.file_name().map(|n| n.to_string_lossy()).unwrap_or_default(),
            points as f64 / median
        );
    }
    Ok(())
}

/// Ray-casting throughput on a simulated scene: rays spread over the sphere from the scene's
/// centre at 1.5 m, cast in parallel (parry BVH), median of `repeat` runs.
fn bench_raycast(
    kind: scanforge_sim::scenes::SceneKind,
    n: usize,
    repeat: usize,
    mesh_out: Option<&std::path::Path>,
    rays_out: Option<&std::path::Path>,
) -> Result<()> {
    use rayon::prelude::*;
    let site = scanforge_sim::scenes::build(kind, 1);
    let b = site.scene.mesh.bounds().ok_or_else(|| anyhow::anyhow!("empty scene"))?;
    let origin = [0.5 * (b.min[0] + b.max[0]) + 0.37, 0.5 * (b.min[1] + b.max[1]) + 0.21, 1.5];
    // A Fibonacci sphere: evenly spread, deterministic directions.
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let dirs: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            [r * (golden * i as f64).cos(), r * (golden * i as f64).sin(), z]
        })
        .collect();
    if let Some(path) = mesh_out {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        scanforge_formats::ply::write_mesh(&site.scene.mesh, &mut w)?;
    }
    if let Some(path) = rays_out {
        let bytes: Vec<u8> =
            dirs.iter().flat_map(|d| origin.iter().chain(d.iter()).flat_map(|v| (*v as f32).to_le_bytes())).collect();
        std::fs::write(path, bytes)?;
    }
    let mut seconds = Vec::new();
    let mut hits = 0;
    for _ in 0..repeat.max(1) {
        let started = std::time::Instant::now();
        hits = dirs.par_iter().filter(|d| site.scene.hit(origin, **d, 100.0).is_some()).count();
        seconds.push(started.elapsed().as_secs_f64());
    }
    seconds.sort_by(f64::total_cmp);
    let median = seconds[seconds.len() / 2];
    println!(
        "{{\"scene\": {:?}, \"triangles\": {}, \"rays\": {n}, \"hits\": {hits}, \"median_s\": {median:.4}, \"rays_per_s\": {:.0}}}",
        format!("{kind:?}").to_lowercase(),
        site.scene.triangles(),
        n as f64 / median
    );
    Ok(())
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().enable_all().build()?)
}

async fn token(action: TokenAction, data_dir: &std::path::Path) -> Result<()> {
    let tokens = scanforge_server::open_data_dir(data_dir).await?.tokens;
    match action {
        TokenAction::Create { tenant, name } => {
            let (id, secret) = tokens.create(&tenant, &name).await?;
            println!("token {id} for tenant {tenant} (shown once; store it now):");
            println!("{secret}");
        }
        TokenAction::List => {
            for t in tokens.list().await? {
                let state = t.revoked_at.map(|at| format!("revoked {at}")).unwrap_or_else(|| "active".into());
                println!("{}\t{}\t{}\tcreated {}\t{state}", t.id, t.tenant, t.name, t.created_at);
            }
        }
        TokenAction::Revoke { id } => {
            if !tokens.revoke(&id).await? {
                anyhow::bail!("no active token {id}");
            }
            println!("revoked {id}");
        }
    }
    Ok(())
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
