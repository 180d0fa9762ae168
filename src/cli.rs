//! The command line: clap definitions only; each command lives in `commands/`.

use std::path::PathBuf;

use clap::{ArgAction, Args, Parser, Subcommand};
use symlight_core::SolveOptions;

/// Capture, relight and edit on-set lighting from symmetric-lighting photographs.
#[derive(Debug, Parser)]
#[command(name = "symlight", version, about, propagate_version = true)]
pub struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Only errors.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// The largest image (width × height) any reader accepts; larger headers are refused before
    /// anything is allocated (default 8192×8192 = 67108864).
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_pixels: Option<u64>,
    #[command(subcommand)]
    pub command: Command,
}

/// How to solve: the flags `solve` and `ingest` share.
#[derive(Debug, Clone, Args)]
pub struct SolveFlags {
    /// The working space, recorded in the solved file: what relit files are written in and
    /// colours are given in (default: the config's scene_linear role). The solve itself runs
    /// in the capture space, the one the fixture colours were measured in.
    #[arg(long, value_name = "NAME")]
    pub working_space: Option<String>,
    /// Treat NaN or infinite pixels as unlit (counted in the log) instead of failing.
    #[arg(long)]
    pub allow_non_finite: bool,
    /// Do not estimate and undo the camera's movement between frames.
    #[arg(long)]
    pub no_align: bool,
    /// Keep the reflectance as each pixel's solve gives it, instead of filtering it by the
    /// noise model (which takes out the noise the light colours amplify).
    #[arg(long)]
    pub no_denoise: bool,
    /// Where a frame's own colour tags (EXR symlight:colorspace or chromaticities) contradict
    /// the manifest's colour space, warn and read it in the manifest's space instead of failing.
    #[arg(long)]
    pub trust_manifest: bool,
    /// The sample type of the solved EXR's channels (half: under 40% of the size, and relit
    /// looks within about 0.005 mean ΔE00 of float's; values beyond ±65504 are refused).
    #[arg(long, value_enum, default_value_t = PixelTypeArg::Float)]
    pub pixel_type: PixelTypeArg,
    /// The solved EXR's compression.
    #[arg(long, value_enum, default_value_t = CompressionArg::Piz)]
    pub compression: CompressionArg,
}

impl SolveFlags {
    /// How these flags ask the solved EXR to be written.
    pub fn file(&self) -> symlight_core::io::SolvedFile {
        symlight_core::io::SolvedFile { pixel: self.pixel_type.into(), compression: self.compression.into() }
    }

    /// The library's options these flags ask for.
    pub fn options(&self, lights: bool) -> SolveOptions {
        SolveOptions {
            allow_non_finite: self.allow_non_finite,
            working_space: self.working_space.clone(),
            lights,
            align: !self.no_align,
            denoise: !self.no_denoise,
            trust_manifest: self.trust_manifest,
        }
    }
}

/// What `ingest` and `watch` share: how to solve and which looks to add.
#[derive(Debug, Clone, Args)]
pub struct IngestFlags {
    /// Looks to add as USD variants and previews (schemas/looks.schema.json). For `watch`: the
    /// looks of every set that holds no looks.json of its own beside its manifest.
    #[arg(long, value_name = "LOOKS.json")]
    pub looks: Option<PathBuf>,
    #[command(flatten)]
    pub solve: SolveFlags,
}

impl IngestFlags {
    /// The library's options these flags ask for.
    pub fn options(&self) -> symlight_ingest::IngestOptions {
        symlight_ingest::IngestOptions {
            solve: self.solve.options(false),
            looks: self.looks.clone(),
            file: self.solve.file(),
        }
    }
}

impl SolveFlags {
    /// These flags as `symlight ingest` arguments (what a farm job runs).
    pub fn to_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(space) = &self.working_space {
            args.extend(["--working-space".to_string(), space.clone()]);
        }
        for (set, flag) in [
            (self.allow_non_finite, "--allow-non-finite"),
            (self.no_align, "--no-align"),
            (self.no_denoise, "--no-denoise"),
            (self.trust_manifest, "--trust-manifest"),
        ] {
            if set {
                args.push(flag.to_string());
            }
        }
        let file = self.file();
        if file.pixel != symlight_core::io::PixelType::default() {
            args.extend(["--pixel-type".to_string(), file.pixel.name().to_string()]);
        }
        if file.compression != symlight_core::io::Compression::default() {
            args.extend(["--compression".to_string(), file.compression.name().to_string()]);
        }
        args
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Solve a capture: frames → β per fixture and the reflectance image, in one EXR.
    Solve {
        /// The capture manifest (JSON, schemas/capture.schema.json).
        manifest: PathBuf,
        /// The solved EXR to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Write each fixture's separated image (light.FIXTURE.R/G/B) even where it adds nothing
        /// to β and the reflectance.
        #[arg(long)]
        lights: bool,
        #[command(flatten)]
        solve: SolveFlags,
    },
    /// The whole per-capture job: solve, then the solved EXR, a USD light rig and previews in OUT/NAME/.
    Ingest {
        /// The capture manifest.
        manifest: PathBuf,
        /// The folder that receives NAME/NAME.exr, NAME.usda and previews (NAME/ is replaced
        /// as a whole).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        ingest: IngestFlags,
    },
    /// Watch set storage and ingest every capture set exactly once per content (into OUT/NAME/).
    Watch(WatchArgs),
    /// What the watcher did: every set version, its state, attempts and completions.
    Status {
        /// The watcher's output folder.
        out: PathBuf,
        /// Print JSON: {"watcher": {"pid", "alive", "last_scan_at", "version", ...}, "sets": [{"name",
        /// "hash", "state", "source", "queued_at", "started_at", "finished_at", "duration_s",
        /// "attempts", "completed", "job", "job_state"}, ...]}.
        #[arg(long)]
        json: bool,
    },
    /// Relight a solved capture with new fixture colours and gains.
    Relight(RelightArgs),
    /// Edit β in the gradient domain (scale, rotate, translate, diffuse, sharpen, paint) and write a solved EXR.
    Edit {
        /// A solved EXR from `symlight solve` (or an earlier edit).
        solved: PathBuf,
        /// An edit, e.g. 'scale fixture=key amount=1.5 mask=m.png feather=8' (repeatable, applied in order).
        #[arg(long = "op", value_name = "EDIT")]
        ops: Vec<String>,
        /// A JSON edit list (schemas/edit.schema.json), applied before any --op.
        #[arg(long, value_name = "EDITS.json")]
        edits: Option<PathBuf>,
        /// Replace β with maps edited in another tool first: an EXR with beta.FIXTURE channels, or
        /// with --fixture any image holding that fixture's β in its first channel.
        #[arg(long, value_name = "FILE")]
        import_beta: Option<PathBuf>,
        /// With --import-beta: the fixture the image holds.
        #[arg(long, requires = "import_beta")]
        fixture: Option<String>,
        /// The edited solved EXR to write (same layout as the input).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// CIEDE2000 statistics of an image against a reference.
    Eval {
        /// The image to judge (RGB EXR).
        relit: PathBuf,
        /// The reference (RGB EXR).
        truth: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Scene-linear luminance taken as diffuse white (L* = 100).
        #[arg(long, default_value_t = 1.0, value_parser = positive::<f64>)]
        white: f64,
        /// Colour space of both images (default: the files' symlight:colorspace, else scene_linear).
        #[arg(long)]
        colorspace: Option<String>,
        /// Also write a ΔE00 heat map here (PNG: black 0, blue 0.5, green 1, yellow 2.3, red ≥ 5).
        #[arg(long, value_name = "PNG")]
        heatmap: Option<PathBuf>,
        /// Also write the statistics and histogram here as JSON.
        #[arg(long, value_name = "JSON")]
        report: Option<PathBuf>,
    },
    /// Time the solve and relight kernels against the memory-bandwidth floor.
    Bench {
        /// Image size, WIDTHxHEIGHT.
        #[arg(long, default_value = "3840x2160")]
        size: String,
        /// Timed runs per median.
        #[arg(long, default_value_t = 15)]
        runs: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Also time scipy's DCT Poisson solve on the same field with this Python (numpy + scipy).
        #[arg(long, value_name = "PYTHON")]
        scipy: Option<PathBuf>,
        /// Also time both OpenFX effects rendering a frame in the test host, with the folder
        /// `make ofx` builds (target/ofx: symlight-ofx-host and symlight.ofx.bundle).
        #[arg(long, value_name = "DIR")]
        ofx: Option<PathBuf>,
        /// Also time a whole `symlight ingest` of a sample capture set (swap pair and dark frame)
        /// and, when `oiiotool` is on PATH, OpenImageIO doing the same reads and writes.
        #[arg(long)]
        ingest: bool,
        /// The sample set's size for `--ingest`, WIDTHxHEIGHT.
        #[arg(long, value_name = "SIZE", default_value = "1920x1080", requires = "ingest")]
        ingest_size: String,
    },
    /// Measure the fixtures' colours from calibration frames (each fixture alone on a grey card,
    /// or an OLAT set) and write them into a manifest as emit values.
    Calibrate {
        /// The capture manifest whose emit values to calibrate.
        manifest: PathBuf,
        /// A calibration frame: fixture FIXTURE alone, in its colour of schedule frame K, on the
        /// grey card (repeatable).
        #[arg(long = "frame", value_name = "K:FIXTURE=FILE", value_parser = crate::commands::calibrate::parse_measurement, required_unless_present = "noise")]
        frames: Vec<symlight_core::calibrate::Measurement>,
        /// Two frames of the same light (the same shot taken twice, nothing changed), whose
        /// difference measures the sensor's noise: written as the manifest's `noise`.
        #[arg(long, value_name = "A,B", value_parser = crate::commands::calibrate::parse_pair)]
        noise: Option<[PathBuf; 2]>,
        /// A dark frame (every fixture off) to take off each calibration frame.
        #[arg(long, value_name = "FILE")]
        dark: Option<PathBuf>,
        /// The grey card's pixels, X,Y,W,H from the top left (default: the whole frame).
        #[arg(long, value_name = "X,Y,W,H", value_parser = parse_region)]
        region: Option<[usize; 4]>,
        /// The card's reflectance (18% grey by default).
        #[arg(long, default_value_t = 0.18, value_parser = positive::<f32>)]
        card_reflectance: f32,
        /// The calibrated manifest to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// What a solved or relit EXR, a capture manifest, a looks file or a light rig holds:
    /// fixtures, captured colours, capture and working spaces, layers, looks and provenance.
    Info {
        /// The file (.exr, .json or .usda).
        file: PathBuf,
        /// Print JSON: {"kind", "file", "fixtures", "captured", "capture_colorspace",
        /// "working_colorspace", "layers", "looks", "provenance", ...}.
        #[arg(long)]
        json: bool,
    },
    /// Write a Nuke script that relights a solved capture with the OpenFX plugin: Read, the
    /// Shuffles of each layer, RelightSolved with the fixtures and captured colours filled in,
    /// the ambient added back, and the conversion into the working space.
    Nuke {
        /// A solved EXR from `symlight solve` or `ingest`.
        solved: PathBuf,
        /// The Nuke script to write.
        #[arg(short, long, value_name = "SCRIPT.nk")]
        output: PathBuf,
    },
    /// Serve the on-set preview: a web page that relights a capture in the browser, saves looks
    /// into its looks file and USD rig, and paints local light edits.
    Preview {
        /// An ingest folder (OUT/NAME/), an ingest root (OUT/: every finished capture) or a
        /// solved EXR.
        path: PathBuf,
        /// The address to listen on; any but loopback requires the token.
        #[arg(long, default_value = "127.0.0.1:8750", value_name = "ADDR:PORT")]
        bind: std::net::SocketAddr,
        /// The token every request must carry (generated and printed in the URL when binding
        /// beyond loopback without one).
        #[arg(long)]
        token: Option<String>,
    },
    /// Run the whole job on a built-in sample scene, checked against its ground truth.
    Demo {
        /// Where to write the sample capture and the results.
        #[arg(long, default_value = "symlight-demo")]
        out: PathBuf,
    },
}

/// `X,Y,W,H` of non-negative integers.
fn parse_region(text: &str) -> Result<[usize; 4], String> {
    let values: Vec<usize> = text
        .split(',')
        .map(|v| v.trim().parse().map_err(|_| format!("{v:?} is not a pixel count")))
        .collect::<Result<_, _>>()?;
    values.try_into().map_err(|_| "expected X,Y,W,H".to_string())
}

/// `symlight watch`'s arguments.
#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// The folder capture sets arrive in.
    pub root: PathBuf,
    /// Where outputs, the journal and the status go.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub ingest: IngestFlags,
    /// Poll every SECS seconds instead of using file events (default 1 s when given bare;
    /// automatic on NFS, SMB/CIFS and FUSE).
    #[arg(long, value_name = "SECS", num_args = 0..=1, default_missing_value = "1")]
    pub poll: Option<f64>,
    /// Jobs in flight at once: local ingests, or farm jobs submitted and not yet finished.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Seconds a set must be unchanged (the quiet period) before it is ingested; on a local
    /// filesystem its files' own change times count (a set moved in whole starts at once).
    #[arg(long, default_value_t = 2.0, value_name = "SECS")]
    pub settle: f64,
    /// Seconds an incomplete set may stay unchanged before it is failed.
    #[arg(long, default_value_t = 300.0, value_name = "SECS")]
    pub give_up: f64,
    /// Where ingests run: in this process, or as jobs on a Slurm or OpenCue farm (which must
    /// see ROOT and OUT at the same paths).
    #[arg(long, value_enum, default_value_t = ExecutorKind::Local)]
    pub executor: ExecutorKind,
    /// Farm executors: resubmissions of a failed or cancelled job before its set is failed.
    #[arg(long, default_value_t = 3)]
    pub retries: u32,
    /// Farm executors: seconds before the first resubmission (doubling for each further one).
    #[arg(long, default_value_t = 10.0, value_name = "SECS")]
    pub retry_backoff: f64,
    /// Farm executors: the command a job runs, before `MANIFEST --out STAGING` (default: this
    /// binary's path and `ingest`; give a wrapper if the farm needs one, e.g. to load modules).
    #[arg(long, value_name = "COMMAND", num_args = 1.., allow_hyphen_values = true)]
    pub farm_command: Option<Vec<String>>,
    /// Slurm: the partition (sbatch --partition).
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm: the account (sbatch --account).
    #[arg(long)]
    pub account: Option<String>,
    /// Farm executors: CPUs per job (Slurm --cpus-per-task, OpenCue cores).
    #[arg(long, value_name = "N")]
    pub cpus_per_job: Option<u32>,
    /// Farm executors: memory per job, e.g. 4G (Slurm --mem, OpenCue memory).
    #[arg(long, value_name = "SIZE")]
    pub mem_per_job: Option<String>,
    /// Slurm: an extra sbatch argument, as one word (repeatable), e.g. --sbatch-arg=--qos=high.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// OpenCue: a Python with opencue-pyoutline and opencue-pycue 1.37 (Cuebot from
    /// OPENCUE_HOSTS or opencue.yaml).
    #[arg(long, value_name = "PYTHON", default_value = "python3")]
    pub opencue_python: PathBuf,
    /// OpenCue: the show jobs are launched in.
    #[arg(long, value_name = "SHOW", default_value = "symlight")]
    pub opencue_show: String,
    /// OpenCue: the service (default: pyoutline's shell service).
    #[arg(long, value_name = "SERVICE")]
    pub opencue_service: Option<String>,
    /// OpenCue: write each job's spec to OUT/.symlight/jobs/ and launch nothing.
    #[arg(long)]
    pub opencue_dry_run: bool,
}

/// Where `symlight watch` runs ingests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorKind {
    /// Threads of the watcher process.
    Local,
    /// Slurm batch jobs (sbatch; states from squeue and the jobs' exit records).
    Slurm,
    /// OpenCue jobs built with its Python client libraries.
    Opencue,
}

/// An EXR's sample type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PixelTypeArg {
    /// 16-bit half float (Nuke's default; values beyond ±65504 are refused).
    Half,
    /// 32-bit float (exact: a frame relit with its own colours comes back to the bit).
    Float,
}

impl From<PixelTypeArg> for symlight_core::io::PixelType {
    fn from(arg: PixelTypeArg) -> Self {
        match arg {
            PixelTypeArg::Half => symlight_core::io::PixelType::Half,
            PixelTypeArg::Float => symlight_core::io::PixelType::Float,
        }
    }
}

/// An EXR compression (OpenEXR's names; all lossless).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CompressionArg {
    /// None: the largest files.
    None,
    /// Run-length.
    Rle,
    /// Deflate, one scanline per block.
    Zips,
    /// Deflate, 16 scanlines per block.
    Zip,
    /// Wavelet + Huffman (OpenEXR's choice for grainy images; the fastest to write here).
    Piz,
}

impl From<CompressionArg> for symlight_core::io::Compression {
    fn from(arg: CompressionArg) -> Self {
        use symlight_core::io::Compression;
        match arg {
            CompressionArg::None => Compression::None,
            CompressionArg::Rle => Compression::Rle,
            CompressionArg::Zips => Compression::Zips,
            CompressionArg::Zip => Compression::Zip,
            CompressionArg::Piz => Compression::Piz,
        }
    }
}

/// `symlight relight`'s arguments.
#[derive(Debug, clap::Args)]
pub struct RelightArgs {
    /// A solved EXR from `symlight solve`.
    pub solved: PathBuf,
    /// The RGB EXR to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// A fixture's new colour, NAME=R,G,B (linear, in the working space; 0,0,0 removes the
    /// light), or NAME=3200K or NAME=3200K,TINT (a black body, Δuv tint); repeatable. Fixtures not named keep
    /// their frame colour.
    #[arg(long = "light", value_name = "NAME=R,G,B|NAME=3200K")]
    pub lights: Vec<String>,
    /// A fixture's intensity gain, NAME=GAIN (repeatable).
    #[arg(long = "gain", value_name = "NAME=GAIN")]
    pub gains: Vec<String>,
    /// Start from the looks in this file (schemas/looks.schema.json); without --look, every
    /// look is written, as OUTPUT's stem + .LOOK.exr.
    #[arg(long, value_name = "LOOKS.json")]
    pub looks: Option<PathBuf>,
    /// With --looks: the one look to write to OUTPUT.
    #[arg(long, requires = "looks", value_name = "NAME")]
    pub look: Option<String>,
    /// Start from frame K's colours instead of frame 0's.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub frame: usize,
    /// Leave the ambient (dark) frame out.
    #[arg(long)]
    pub no_ambient: bool,
    /// Also write an sRGB PNG preview here.
    #[arg(long, value_name = "PNG")]
    pub preview: Option<PathBuf>,
    /// Exposure gain applied to the preview only.
    #[arg(long, default_value_t = 1.0, value_parser = positive::<f32>)]
    pub preview_exposure: f32,
    /// Add an alpha channel (A = 1: the relit image covers the frame), as a comp's Read expects.
    #[arg(long)]
    pub alpha: bool,
    /// The sample type of OUTPUT's channels.
    #[arg(long, value_enum, default_value_t = PixelTypeArg::Float)]
    pub pixel_type: PixelTypeArg,
    /// OUTPUT's compression.
    #[arg(long, value_enum, default_value_t = CompressionArg::Piz)]
    pub compression: CompressionArg,
    /// The space OUTPUT is written in and --light and looks colours are given in (default:
    /// the one the solve recorded, else the config's scene_linear). The relight itself runs
    /// in the capture space.
    #[arg(long, value_name = "NAME")]
    pub working_space: Option<String>,
}

/// Logs on stderr: warnings and errors, plus the watcher's one line per finished set, by
/// default; colour only when stderr is a terminal and `NO_COLOR` is unset (no escape codes in a
/// log file or the journal of a systemd unit).
pub fn init_logging(cli: &Cli) {
    use std::io::IsTerminal;
    let sets = symlight_watcher::SETS_TARGET;
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => "error".to_string(),
        (false, 0) => format!("warn,{sets}=info"),
        (false, 1) => "info".to_string(),
        (false, _) => "debug".to_string(),
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .with_target(false)
        .init();
}

/// A finite number above 0 (`--white`, exposures, reflectances): 0, NaN, `inf` and overflowing
/// literals such as `1e999` are refused at parse time.
fn positive<T: std::str::FromStr + Into<f64> + Copy>(text: &str) -> Result<T, String> {
    let value: T = text.trim().parse().map_err(|_| format!("{text:?} is not a number"))?;
    let wide: f64 = value.into();
    if !wide.is_finite() || wide <= 0.0 {
        return Err(format!("{text} must be a finite number above 0"));
    }
    Ok(value)
}
