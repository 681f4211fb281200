//! Commands of the `detp` binary. Each command parses its flags, calls the library and
//! prints; no light transport is computed here.

mod assets;
mod batch;
mod bench;
mod commands;
mod compare;
mod irradiance;
mod merge;
mod progress;
mod reference;
mod render;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use detp::estimate::NearPathCount;
use std::path::PathBuf;

/// Global illumination by Density Estimation on the Tangent Plane, with Intel Embree.
#[derive(Parser)]
#[command(
    name = "detp",
    version,
    about,
    long_about = None,
    after_help = "Environment: DETP_EMBREE_CONFIG, when set, is passed to Embree's device as its config string: e.g. isa=sse4.2 forces Embree's SSE4.2 kernels (sse2, sse4.2, avx, avx2 or avx512; any other isa= is refused). Results do not depend on the kernels but for rare ties at triangle edges (docs/cluster-runs.md)"
)]
struct Cli {
    /// Worker threads (default: every core). Results do not depend on it.
    #[arg(long, global = true, value_name = "N")]
    threads: Option<usize>,
    /// Refuse runs whose ray store or disc index would need more memory than this:
    /// bytes with a unit (500MB, 4GiB) or a share of the machine's memory (50%).
    /// Default: half of the machine's memory.
    #[arg(long, global = true, value_name = "SIZE", value_parser = parse_memory)]
    max_memory: Option<u64>,
    /// Build quality of the triangle BVH, for commands that trace rays: low (Morton
    /// build: quickest to build, slowest rays), medium (binned SAH), high (SAH with
    /// spatial splits: slowest to build, quickest rays), or auto: the one that makes build
    /// time plus the run's expected tracing time smallest, from the triangle count and the
    /// rays the run will cast (docs/benchmarks.md). Rays hit the same triangles at the same
    /// distances whichever is built.
    #[arg(long, global = true, value_enum, default_value = "auto")]
    bvh_quality: BvhQuality,
    #[command(subcommand)]
    command: Command,
}

/// `--bvh-quality`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BvhQuality {
    Auto,
    Low,
    Medium,
    High,
}

impl BvhQuality {
    /// The build quality to use for `triangles` triangles and `expected_rays` rays.
    pub fn resolve(self, triangles: usize, expected_rays: f64) -> detp::embree::BuildQuality {
        use detp::embree::BuildQuality;
        match self {
            BvhQuality::Auto => detp::bvh::choose_quality(triangles, expected_rays),
            BvhQuality::Low => BuildQuality::Low,
            BvhQuality::Medium => BuildQuality::Medium,
            BvhQuality::High => BuildQuality::High,
        }
    }
}

/// `--bvh-quality` as given on the command line, set once in [`run`].
static BVH_QUALITY: std::sync::OnceLock<BvhQuality> = std::sync::OnceLock::new();

/// The `--bvh-quality` of this run (auto when none was parsed, as in tests of the library).
pub fn bvh_quality() -> BvhQuality {
    BVH_QUALITY.get().copied().unwrap_or(BvhQuality::Auto)
}

#[derive(Subcommand)]
enum Command {
    /// Print what a glTF scene holds for light transport: triangles, materials, lights
    /// with their power (and the --sun and --sky given), cameras, bounds, and what was
    /// dropped or ignored; for a scene with no light, how to add one.
    Info {
        /// The scene (.gltf or .glb).
        scene: PathBuf,
        #[command(flatten)]
        load: LoadFlags,
    },
    /// Trace photons from the scene's lights (and --sun, --sky) and write their ray
    /// segments to a ray file.
    Trace {
        /// The scene (.gltf or .glb).
        scene: PathBuf,
        /// Photons to emit, shared among lights in proportion to their power (1e6 style allowed).
        #[arg(long, default_value = "1e5", value_parser = parse_count)]
        photons: u64,
        /// Random seed; the same seed gives the same rays at any thread count.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Bounces after which a path stops even if Russian roulette would continue (1-127).
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u8).range(1..=127))]
        max_bounces: u8,
        /// Where to write the ray file (format: docs/file-formats.md); written atomically.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        #[command(flatten)]
        load: LoadFlags,
    },
    /// Irradiance at points by DETP (or the photon map), written as CSV
    /// (x,y,z,nx,ny,nz,E_r,E_g,E_b with standard errors, bias estimates, error bars and
    /// each point's disc radius; W/m², linear RGB) and, for vertices, as the lit scene in
    /// glTF.
    Irradiance(IrradianceFlags),
    /// Path-traced irradiance at points with a standard error per point: the independent
    /// reference. CSV: x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b (W/m²), then the tail
    /// diagnostic spp,max_share,max_shift.
    Reference(ReferenceFlags),
    /// Speed against error: DETP (methods × photons × radii × Q), the photon map
    /// (photons × k), the landing estimator (photons × radii) and per-point path tracing
    /// (× paths per point) on the same points, each timed and measured against a
    /// path-traced reference. Writes compare.csv, compare.md (with the headline: how much
    /// faster DETP is than path tracing at equal error, at these points, 10⁴ and 10⁵) and
    /// plots (SVG, PNG) of error against time and of time against r = Δx/d.
    Compare(CompareFlags),
    /// Render the scene lit by DETP to an EXR image of linear radiance
    /// L = Le + albedo/π·E (W/(m²·sr)), one primary ray per pixel centre (or --spp); with
    /// --sky, rays that leave the scene upwards show the sky's radiance.
    Render(RenderFlags),
    /// Run the jobs of a TOML file (scene × command × parameters × outputs), one results
    /// folder per job with its outputs and stats.json. A rerun skips the jobs whose outputs
    /// are complete; a failing job is reported and the others go on; the exit status is
    /// non-zero when any job failed. Format: docs/batch-jobs.md.
    Batch {
        /// The jobs file.
        jobs: PathBuf,
        /// Where the job folders go (default: the file's `results` key, else
        /// NAME-results beside a jobs file NAME.toml).
        #[arg(long, value_name = "DIR")]
        results: Option<PathBuf>,
    },
    /// Combine the partial files of a sharded `irradiance` or `render` run (made with
    /// --shard I/N --partial FILE) into exactly what the one-machine run writes: the job's
    /// own outputs, or those given with --out. A missing, repeated, damaged or foreign part
    /// is refused (exit 2) and nothing is written. Run it where the shards ran: it loads
    /// the job's scene and points again. Format and Slurm use: docs/cluster-runs.md.
    Merge(MergeFlags),
    /// Generate a test scene as glTF.
    #[command(subcommand)]
    Scene(SceneCommand),
    /// Measure speed. Prints medians of repeated runs measured in one process.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Print the shell completion script for SHELL to stdout, for a detp built from
    /// source (the Debian package installs bash, zsh and fish completions itself), e.g.
    /// `detp completions bash > ~/.local/share/bash-completion/completions/detp`.
    Completions {
        /// The shell the script is for.
        shell: clap_complete::Shell,
    },
    /// Write the man pages (man/detp.1 and one page per command) and the bash, zsh and
    /// fish completions under DIR: what scripts/build-deb packages.
    #[command(hide = true)]
    GenerateAssets {
        /// The folder to fill (created if missing); man/ and completions/ go under it.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct MergeFlags {
    /// The partial files, one per shard of the job, in any order.
    #[arg(required = true, value_name = "PART.partial")]
    parts: Vec<PathBuf>,
    /// Outputs to write instead of the job's own (repeat for several): .csv, .glb or
    /// .gltf for irradiance, one .exr for render.
    #[arg(long, value_name = "FILE")]
    out: Vec<PathBuf>,
    /// Also write the run statistics as JSON (phase times summed over the shards).
    #[arg(long, value_name = "FILE.json")]
    stats: Option<PathBuf>,
    /// render: write this PNG preview instead of the job's own.
    #[arg(long, value_name = "FILE.png")]
    preview: Option<PathBuf>,
    /// Only check each file (format, size, checksum) and print its shard and job; exit 2
    /// if any is damaged. Writes nothing. Takes a clip stage's files (FILE.clip) too.
    #[arg(long)]
    check: bool,
}

#[derive(Subcommand)]
enum SceneCommand {
    /// A tree on a ground plane like the paper's first tree scene (§3).
    Tree {
        /// Exact number of triangles (ground, branches, leaves; at least 14).
        #[arg(long, default_value = "72500", value_parser = parse_count)]
        triangles: u64,
        /// Random seed for the branching and the leaves.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output file: .glb, or .gltf with the buffer embedded.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// A forest: one tree of the tree scene's kind placed many times on a ground plane,
    /// as glTF instancing (one mesh, a node per tree) or, with --baked, a copy per tree.
    Forest {
        /// Number of trees, on a jittered grid 6 m apart.
        #[arg(long, default_value = "100", value_parser = parse_count)]
        trees: u64,
        /// Triangles of one tree (bark and leaves; at least 12).
        #[arg(long, default_value = "10000", value_parser = parse_count)]
        triangles_per_tree: u64,
        /// Random seed for the tree and the placements.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Copy every tree's triangles (the baked twin) instead of instancing one mesh.
        #[arg(long)]
        baked: bool,
        /// Output file: .glb, or .gltf with the buffer embedded.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// The Cornell box from Cornell's published measured data, in metres.
    Cornell {
        /// Output file: .glb, or .gltf with the buffer embedded.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// A closed 5 m × 2.7 m × 4 m room: cabinets, two wall shelves with a point light
    /// 1 cm under each board, a table with objects, and a ceiling lamp in an open shade.
    Room {
        /// Output file: .glb, or .gltf with the buffer embedded.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// A cluttered 8 m × 3 m × 6 m dining room: a table set for six (plates, bowls,
    /// thin-walled glasses, cutlery, a kettle), slatted chairs, a shelf unit of books, and
    /// four point lights; gaps of 1 to 3 cm that no light reaches directly.
    Dining {
        /// Output file: .glb, or .gltf with the buffer embedded.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Photons/s and segments/s at 1 and 2 threads next to Embree's raw closest-hit rate
    /// on the same triangles and the tracer's very queries replayed alone, with every
    /// segment kept and with only the bounced ones, and where a photon's time goes; all
    /// measured in this run.
    Trace {
        /// Scene to trace (default: the generated 72,500-triangle tree).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Photons per timed run. The bench holds every query the tracer makes and its
        /// answer (about 60 bytes a query).
        #[arg(long, default_value = "2e5", value_parser = parse_count)]
        photons: u64,
        /// Timed runs per configuration; the median is reported.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        #[command(flatten)]
        light: LightFlags,
    },
    /// Every DETP method's time and memory against nR, nP and d, at 1 and 2 threads, and
    /// which wins in each of the paper's zones of r = Δx/d (§3).
    Irradiance {
        /// Scene (default: the generated 72,500-triangle tree); its vertices are the points.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Photon counts (comma-separated).
        #[arg(long, value_delimiter = ',', default_value = "1e5,3e5", value_parser = parse_count)]
        photons: Vec<u64>,
        /// Disc radii (comma-separated; metres or % of the diagonal).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "0.03%,0.06%,0.125%,0.25%,0.5%,1%,2%"
        )]
        radius: Vec<detp::detp::points::Radius>,
        /// Point subsets: every k-th vertex (comma-separated; 1 = all).
        #[arg(long, value_delimiter = ',', default_value = "1,8")]
        every: Vec<usize>,
        /// Methods (comma-separated).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "raw,sphere-cache,box-tree,disc-embree,disc-bvh,disc-octree"
        )]
        methods: Vec<detp::detp::Method>,
        /// Timed runs per configuration; the median is reported.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// raw is skipped above this many ray-disc tests.
        #[arg(long, default_value = "2e10", value_parser = parse_count)]
        max_raw_tests: u64,
        /// A method stops growing d and nR once one run takes longer than this (s).
        #[arg(long, default_value_t = 20.0)]
        cap_seconds: f64,
        /// disc-octree maximum depth (default: until voxels reach the disc diameter, §4.2).
        #[arg(long, value_parser = clap::value_parser!(u32).range(0..=20))]
        octree_depth: Option<u32>,
        /// Measure only what the accurate estimator adds per point: clipping the discs
        /// (rays per disc, at 8 to 64 sectors) and direct light (shadow rays per point).
        #[arg(long)]
        parts_only: bool,
        /// N points uniform over the surface area (seed 1) instead of the vertices.
        #[arg(long, value_name = "N", value_parser = parse_count)]
        samples: Option<u64>,
        /// Count crossings in the supports `detp irradiance` uses (discs clipped in 32
        /// sectors, 6 nested rings) instead of the paper's whole discs.
        #[arg(long)]
        clipped: bool,
        /// Nested radii d, d/2, … each crossing is binned into (comma-separated counts,
        /// 1 to 8; default 6 with --clipped, as `detp irradiance` counts, else 1): each
        /// count is a row, so `--rings 1,6` measures what the per-point radius adds to the
        /// counting — the binning and its levels' sums — against one radius, in one run.
        #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..=8))]
        rings: Vec<u32>,
        #[command(flatten)]
        light: LightFlags,
    },
}

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("point_source").required(true).args(["points", "vertices", "samples"])))]
struct IrradianceFlags {
    /// The scene (.gltf or .glb).
    scene: PathBuf,
    /// Points from a CSV file with the header x,y,z,nx,ny,nz (world coordinates).
    #[arg(long, value_name = "FILE.csv")]
    points: Option<PathBuf>,
    /// The scene's mesh vertices with their normals (the paper's setting).
    #[arg(long)]
    vertices: bool,
    /// N points uniform over the surface area (seeded by --seed).
    #[arg(long, value_name = "N", value_parser = parse_count)]
    samples: Option<u64>,
    #[command(flatten)]
    estimation: EstimationFlags,
    /// Output file, by extension (repeat for several; each written atomically):
    /// .csv — x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b,bias_r,bias_g,bias_b,err_r,err_g,
    /// err_b,d_m: irradiance E (W/m²), its statistical standard error se, the estimated
    /// bias left at the point's disc radius (NaN for the peers, which estimate none), the
    /// error bar err = √(se² + bias²) (about 95 % of points lie within 2·err of the truth,
    /// as measured on the test scenes), and the disc radius d_m the point used (m);
    /// .glb or .gltf — the scene with per-vertex irradiance _IRRADIANCE (W/m²) and
    /// COLOR_0 = (Le + albedo·E/π) × exposure, clipped to 1 (needs --vertices).
    #[arg(long, value_name = "FILE", required = true)]
    out: Vec<PathBuf>,
    /// With --vertices: first cut every triangle so that no edge is longer than this
    /// (metres, or % of the diagonal), for smooth per-vertex output; photons are traced in
    /// the scene as it is.
    #[arg(long, value_name = "LENGTH", value_parser = parse_length)]
    refine: Option<detp::detp::points::Radius>,
    /// Also write run statistics as JSON: time per phase (s), segments, ray-disc tests,
    /// crossings, index sizes, peak memory (bytes).
    #[arg(long, value_name = "FILE.json")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    load: LoadFlags,
}

#[derive(clap::Args)]
struct RenderFlags {
    /// The scene (.gltf or .glb).
    scene: PathBuf,
    /// The glTF camera, by index (0, 1, …) or name. Default: the scene's first camera, or
    /// an automatic one framing the bounds when the scene has none.
    #[arg(long, value_name = "NAME|INDEX")]
    camera: Option<String>,
    /// Image width in pixels (default 512, or from --height and the camera's aspect ratio).
    #[arg(long, value_name = "PIXELS")]
    width: Option<u32>,
    /// Image height in pixels (default: from the width and the camera's aspect ratio).
    #[arg(long, value_name = "PIXELS")]
    height: Option<u32>,
    /// Estimate irradiance with DETP at the pixels' visible points (a disc per sample, or
    /// per --pixel-stride-th) instead of at the visible vertices, interpolated over each
    /// triangle.
    #[arg(long)]
    at_pixels: bool,
    /// With --at-pixels: a disc at every N-th sample along each axis only, the light that
    /// has bounced interpolated between them where they lie on the sample's surface and
    /// within their disc radius (others get their own disc, in a second pass on the
    /// same photons); the direct light at every sample. N² times fewer discs on smooth
    /// surfaces. 1: a disc at every sample. Not with --shard or --target-error
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=16))]
    pixel_stride: u32,
    /// Samples per pixel: a perfect square k² (1, 4, 9, …, 256), on a stratified k × k grid,
    /// averaged (box filter); with --at-pixels each sample gets its own disc.
    #[arg(long, default_value_t = 1, value_parser = parse_square)]
    spp: u32,
    /// Without --at-pixels: cut triangles to edges of at most this length first (metres,
    /// or % of the diagonal), so that vertex values resolve the lighting.
    #[arg(long, value_name = "LENGTH", value_parser = parse_length)]
    refine: Option<detp::detp::points::Radius>,
    /// The EXR to write: linear RGB radiance in W/(m²·sr), ZIP-compressed scan lines.
    #[arg(long, value_name = "FILE.exr")]
    out: PathBuf,
    /// Write 16-bit half floats instead of 32-bit floats.
    #[arg(long)]
    half: bool,
    /// Also write an 8-bit sRGB PNG preview: each channel × exposure, clipped to [0, 1],
    /// sRGB-encoded.
    #[arg(long, value_name = "FILE.png")]
    preview: Option<PathBuf>,
    /// Preview exposure in sr·m²/W (default: the log-average luminance of the lit pixels
    /// maps to 0.18).
    #[arg(long, value_name = "SCALE")]
    exposure: Option<f32>,
    /// Also write the frame's visible points as a points CSV (x,y,z,nx,ny,nz in world
    /// coordinates, metres; a row per sample that sees a surface, in sample order from the
    /// top-left, each normal turned to the side the camera sees): the input of `detp
    /// reference` and `detp compare --points`, to path trace or compare at the picture's
    /// own pixels.
    #[arg(long, value_name = "FILE.csv")]
    hit_points: Option<PathBuf>,
    /// Also write run statistics as JSON.
    #[arg(long, value_name = "FILE.json")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    estimation: EstimationFlags,
    #[command(flatten)]
    load: LoadFlags,
}

/// `--spp`: 1, 4, 9, … 256.
fn parse_square(text: &str) -> Result<u32, String> {
    match text.parse::<u32>() {
        Ok(n) if (1..=256).contains(&n) && n.isqrt() * n.isqrt() == n => Ok(n),
        _ => Err(format!(
            "'{text}' is not a square from 1 to 256 (1, 4, 9, 16, …): samples lie on a k × k grid"
        )),
    }
}

/// `--refine`: metres or a percentage of the diagonal.
fn parse_length(text: &str) -> Result<detp::detp::points::Radius, String> {
    match text.parse::<detp::detp::points::Radius>() {
        Ok(detp::detp::points::Radius::Auto | detp::detp::points::Radius::Global) | Err(_) => Err(format!(
            "'{text}' is not a length: give metres (0.05) or a percentage of the scene's diagonal (2%)"
        )),
        Ok(length) => Ok(length),
    }
}

/// How irradiance is estimated (`detp irradiance`, `detp render`).
#[derive(clap::Args)]
struct EstimationFlags {
    /// raw | sphere-cache | box-tree (the sphere cache's lists around cells of points, in
    /// boxes and normal cones) | disc-embree | disc-bvh (detp's own disc BVH) | disc-octree
    /// (DETP, all the same solution),
    /// photon-map (Jensen's k nearest landings, a peer), landing (the landings within
    /// --radius of the point, from its front, over πd²: a peer with standard errors), or
    /// auto (a DETP method chosen from r = Δx/d, the memory the box tree would need and
    /// the sphere cache's inner-sphere size; printed with the reason).
    #[arg(long, default_value = "auto", value_parser = parse_method)]
    method: detp::estimate::MethodChoice,
    /// Photons to trace (ignored with --rays).
    #[arg(long, default_value = "1e5", value_parser = parse_count)]
    photons: u64,
    /// Disc radius d (also the landing estimator's): metres (0.01) or a percentage of the
    /// scene's bounding-box diagonal (1%) for the paper's one disc at every point (its
    /// half, d/2, only estimates its bias); or auto: a radius for each point, at most d
    /// from the photon density (about 800·(N/10⁶)^(2/3) crossings per disc, so d shrinks
    /// as N^(-1/6)), and down to d/32 where the point's own crossings show bias (a pocket
    /// between objects, a shadow's edge), chosen from the batches' paired differences; or
    /// global: auto's outer d at every point (one radius for the scene, sized from the
    /// photon density: the default before the radius per point, kept to compare with).
    #[arg(long, default_value = "auto")]
    radius: detp::detp::points::Radius,
    /// Direct light: shadow-rays (exact for point, spot and directional lights and --sun,
    /// sampled for emissive surfaces and --sky; DETP then counts only light that has
    /// bounced) or detp (the
    /// paper's pure estimator: DETP counts all light).
    #[arg(long, default_value = "shadow-rays", value_parser = parse_direct)]
    direct: detp::estimate::DirectMode,
    /// With --direct shadow-rays: samples of the emissive surfaces and of the sky (one
    /// occlusion ray each) per point (whole rounds
    /// of 8, at least 16), or auto (rounds of 8 until the relative standard error is below
    /// 0.5 %, 128 to 1024; in `render --pixel-stride` the interpolated samples stop at 2 %).
    #[arg(long, default_value = "auto", value_parser = parse_direct_samples)]
    direct_samples: detp::estimate::direct::DirectSamples,
    /// Clip each disc by the geometry around it (on), or use the paper's whole disc (off).
    #[arg(long, default_value = "on", value_parser = parse_switch, action = clap::ArgAction::Set)]
    clip: bool,
    /// Sectors a clipped disc is cut into: one ray per sector in the tangent plane gives
    /// its free radius.
    #[arg(long, default_value_t = detp::detp::clip::DEFAULT_SECTORS, value_parser = clap::value_parser!(u32).range(1..=4096))]
    clip_sectors: u32,
    /// Random seed for photons and --samples; the same seed gives the same result at any
    /// thread count.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Bounces after which a path stops even if Russian roulette would continue (1-127).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u8).range(1..=127))]
    max_bounces: u8,
    /// sphere-cache: ratio of consecutive sphere radii, 0 < Q < 1 (paper: 0.6-0.7 best).
    #[arg(long, default_value_t = 0.65, value_parser = parse_q)]
    q: f32,
    /// disc-octree: maximum depth 0-20, or auto (the default): until voxels reach the disc
    /// diameter (§4.2).
    #[arg(long, default_value = "auto", value_parser = parse_depth)]
    depth: DepthArg,
    /// photon-map: number of nearest photon landings, or auto: 400·(N/10⁶)^(2/3) for N
    /// photons, so the photon map's noise (1/√k) keeps falling with more photons.
    #[arg(long, default_value = "auto")]
    k: detp::estimate::Neighbours,
    /// Reuse the rays of `detp trace` instead of tracing (must come from the same scene).
    #[arg(long, value_name = "FILE")]
    rays: Option<PathBuf>,
    /// Adaptive stopping: trace the photons in 16 interleaved batches and stop once the
    /// 95th-percentile relative error bar (√(se² + bias²), the CSV's err) over the points
    /// is below this (2% or 0.02);
    /// --photons is then the most that may be traced. The stats record the error reached
    /// and the photons used.
    #[arg(long, value_name = "ERROR", value_parser = parse_fraction)]
    target_error: Option<f64>,
    /// Interleaved photon batches (2-4096): their spread gives each point's standard
    /// error, and a shard takes whole batches, so a run split over more than 16 machines
    /// needs more batches. Changes how the standard errors are grouped, and the irradiance
    /// only by rounding.
    #[arg(long, default_value_t = detp::detp::batches::BATCHES, value_parser = parse_batches)]
    batches: usize,
    /// Trace only shard I of N of the photons (the batches b with b mod N = I) and write
    /// their sums to --partial instead of the outputs; `detp merge` combines the N parts
    /// into exactly this command's outputs. Every shard needs the same command line.
    #[arg(long, value_name = "I/N")]
    shard: Option<detp::estimate::Shard>,
    /// With --shard: the partial-sums file to write (FILE.partial; format:
    /// docs/cluster-runs.md). The --out files name the job's outputs, which the merge writes.
    #[arg(long, value_name = "FILE.partial", requires = "shard")]
    partial: Option<PathBuf>,
    /// With --shard I/N, the job's first stage: clip only the discs i with i mod N = I
    /// and write them to FILE.clip, tracing nothing; every trace shard then reads the N
    /// files through --clipped instead of clipping every disc itself.
    #[arg(
        long,
        value_name = "FILE.clip",
        requires = "shard",
        conflicts_with = "partial"
    )]
    clip_share: Option<PathBuf>,
    /// With --shard and --partial: a file of the job's clip stage (--clip-share); give
    /// it once for each of the stage's N shards. The supports are put together from them,
    /// the same bits as clipping here.
    #[arg(long, value_name = "FILE.clip", requires = "partial")]
    clipped: Vec<PathBuf>,
    /// Paths at the points with other geometry within the outer disc radius d (a pocket
    /// under a bowl, a gap between books, a seat by its slats: where no disc small enough
    /// to follow the light sees enough photons), combined with their DETP values by the
    /// error bars (4 × as many where a pilot shows a heavy tail). auto: 4096 paths at
    /// each, the nearest geometry first, at most one path per 32 photons of the run (so
    /// their share of the time stays bounded: about 0.5–3 µs a path on 2 cores), none with
    /// the peers and in pictures; N: N paths at every such point; 0: none. Shards trace
    /// their own points' paths and the merge weighs them in.
    #[arg(long, value_name = "auto|N", default_value = "auto", value_parser = parse_near_paths)]
    near_paths: NearPathCount,
}

fn parse_near_paths(text: &str) -> Result<NearPathCount, String> {
    match text.trim() {
        "auto" => Ok(NearPathCount::Auto),
        t => match t.parse::<u32>() {
            Ok(n) if n <= 16_777_216 => Ok(NearPathCount::Fixed(n)),
            _ => Err(format!(
                "'{text}' is not a path count: give auto, or 0 to 16777216"
            )),
        },
    }
}

fn parse_batches(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(b) if (2..=detp::estimate::MAX_BATCHES).contains(&b) => Ok(b),
        _ => Err(format!(
            "'{text}' is not a batch count: give 2 to {}",
            detp::estimate::MAX_BATCHES
        )),
    }
}

impl EstimationFlags {
    /// How the run is split: whole, or one shard of it writing its part.
    fn sharding(&self, argv: &[String]) -> Result<irradiance::Sharding, Failure> {
        match (self.shard, &self.partial, &self.clip_share) {
            (Some(shard), Some(partial), _) => Ok(irradiance::Sharding::Shard {
                shard,
                partial: partial.clone(),
                clipped: self.clipped.clone(),
                command: merge::job_command(argv),
            }),
            (Some(shard), None, Some(file)) => Ok(irradiance::Sharding::ClipShare {
                shard,
                file: file.clone(),
                command: merge::job_command(argv),
            }),
            (Some(shard), None, None) => Err(Failure::Input(format!(
                "--shard {shard}: give --partial FILE.partial (a trace shard) or --clip-share FILE.clip (a clip-stage shard)"
            ))),
            _ => Ok(irradiance::Sharding::Whole),
        }
    }

    fn estimation(self, memory_limit: u64) -> detp::estimate::Options {
        detp::estimate::Options {
            method: self.method,
            photons: self.photons,
            radius: self.radius,
            seed: self.seed,
            max_bounces: self.max_bounces,
            q: self.q,
            octree_depth: self.depth.0,
            k: self.k,
            rays: self.rays,
            memory_limit,
            target_error: self.target_error,
            direct: self.direct,
            direct_samples: self.direct_samples,
            clip_sectors: if self.clip { self.clip_sectors } else { 0 },
            batches: self.batches,
            keep_rays: false,
            kept_rays: None,
            near_paths: self.near_paths,
        }
    }
}

/// `--depth`: an octree depth 0–20, or auto (None).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct DepthArg(Option<u32>);

fn parse_depth(text: &str) -> Result<DepthArg, String> {
    if text == "auto" {
        return Ok(DepthArg(None));
    }
    match text.parse::<u32>() {
        Ok(d) if d <= 20 => Ok(DepthArg(Some(d))),
        _ => Err(format!("'{text}' is not a depth: give 0 to 20, or auto")),
    }
}

/// `2%` or `0.02`.
fn parse_fraction(text: &str) -> Result<f64, String> {
    let (number, scale) = match text.trim().strip_suffix('%') {
        Some(n) => (n, 0.01),
        None => (text.trim(), 1.0),
    };
    let x: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a fraction (2% or 0.02)"))?;
    if x * scale > 0.0 && x * scale < 1.0 {
        Ok(x * scale)
    } else {
        Err(format!("'{text}' must lie between 0 and 100%"))
    }
}

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("point_source").required(true).args(["points", "vertices", "samples"])))]
struct ReferenceFlags {
    /// The scene (.gltf or .glb).
    scene: PathBuf,
    /// Points from a CSV file with the header x,y,z,nx,ny,nz (world coordinates).
    #[arg(long, value_name = "FILE.csv")]
    points: Option<PathBuf>,
    /// The scene's mesh vertices with their normals.
    #[arg(long)]
    vertices: bool,
    /// N points uniform over the surface area (seeded by --seed).
    #[arg(long, value_name = "N", value_parser = parse_count)]
    samples: Option<u64>,
    /// Paths per point; the standard error falls as 1/√spp. Heavy-tailed points take
    /// more (--max-spp).
    #[arg(long, default_value = "1024", value_parser = parse_count)]
    spp: u64,
    /// Paths for a heavy-tailed point (default 16 × --spp). A pilot of --spp/4
    /// independent paths per point, not part of the estimate, measures how far its
    /// largest path moves its estimate; where that would exceed --tail-limit standard
    /// errors at --spp paths, the point takes --max-spp paths instead. --max-spp at most
    /// --spp fixes the count and skips the pilot.
    #[arg(long, value_name = "N", value_parser = parse_count)]
    max_spp: Option<u64>,
    /// Standard errors by which one path may move a point's estimate before the point is
    /// heavy-tailed (its sample variance then rests on a few paths). Reported per point
    /// as max_shift.
    #[arg(long, value_name = "Z", default_value_t = detp::reference::DEFAULT_TAIL_LIMIT, value_parser = parse_positive)]
    tail_limit: f64,
    /// Random seed; the same seed gives the same result at any thread count.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Path length cap (Russian roulette usually ends paths first).
    #[arg(long, default_value_t = 100)]
    max_depth: u32,
    /// Output CSV: x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b (W/m²), then spp (paths in
    /// the estimate), max_share (the largest path's share of it) and max_shift (standard
    /// errors it moves without that path). Written atomically.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
    #[command(flatten)]
    load: LoadFlags,
}

#[derive(clap::Args)]
struct CompareFlags {
    /// The scene (.gltf or .glb).
    scene: PathBuf,
    /// Points from a CSV file with the header x,y,z,nx,ny,nz (world coordinates).
    #[arg(long, value_name = "FILE.csv")]
    points: Option<PathBuf>,
    /// The scene's mesh vertices with their normals.
    #[arg(long)]
    vertices: bool,
    /// N points uniform over the surface area (seeded by --seed).
    #[arg(long, value_name = "N", value_parser = parse_count)]
    samples: Option<u64>,
    /// A `detp reference` CSV to compare against (its points are used); without it the
    /// reference is path traced at the points and written to OUT_DIR/reference.csv.
    #[arg(long, value_name = "FILE.csv")]
    reference: Option<PathBuf>,
    /// Paths per point for the reference, when it is computed (its noise should stay well
    /// below the errors compared: see the reference-noise column).
    #[arg(long, value_name = "N", default_value = "16384", value_parser = parse_count)]
    reference_spp: u64,
    /// Estimators (comma-separated): auto (the DETP method --method auto picks), raw,
    /// sphere-cache, box-tree, disc-embree, disc-bvh, disc-octree (DETP), photon-map,
    /// landing (peers). All run
    /// through the same pipeline on the same photons, with the same direct light by shadow
    /// rays, computed once and timed into each one's seconds.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "auto,photon-map,landing",
        value_parser = parse_method
    )]
    methods: Vec<detp::estimate::MethodChoice>,
    /// Photon counts (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1e5,1e6", value_parser = parse_count)]
    photons: Vec<u64>,
    /// Radii for DETP's discs and the landing estimator (comma-separated): metres, % of
    /// the diagonal, auto (from the photon density, a radius per point, as in `detp
    /// irradiance`) or global (auto's outer d at every point: `auto,global` compares the
    /// two at equal error).
    #[arg(long, value_delimiter = ',', default_value = "auto,1%")]
    radius: Vec<detp::detp::points::Radius>,
    /// Sphere-cache ratios Q to try (comma-separated; the paper finds 0.6–0.7 best).
    #[arg(long, value_delimiter = ',', default_value = "0.65", value_parser = parse_q)]
    q: Vec<f32>,
    /// photon-map: nearest landings to try (comma-separated): counts, or auto
    /// (400·(N/10⁶)^(2/3) for N photons).
    #[arg(long, value_delimiter = ',', default_value = "auto,50")]
    k: Vec<detp::estimate::Neighbours>,
    /// Per-point path tracing, the user's alternative (`detp reference`): paths per point
    /// to time (comma-separated), each run with its own seed and its error measured
    /// against the reference; 0 alone skips it.
    #[arg(long, value_name = "N,…", value_delimiter = ',', default_value = "64,256,1024,4096", value_parser = parse_count)]
    spp: Vec<u64>,
    /// The headline's timing run, for its 10⁴- and 10⁵-point figures: each headline DETP
    /// row (the least error, and the cheapest at --at-error) is timed again at the sweep's
    /// points and at this many points sampled over the surfaces, and path tracing (256
    /// paths per point) at those, back to back (0: skip).
    #[arg(long, value_name = "N", default_value = "1e4", value_parser = parse_count)]
    timing_points: u64,
    /// A second headline at this error (2% or 0.02): the DETP configuration reaching it
    /// with the fewest photons, then the smallest radius, against path tracing.
    #[arg(long, value_name = "ERROR", default_value = "2%", value_parser = parse_fraction)]
    at_error: f64,
    /// Random seed (photons, samples, reference, path tracing).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Paths at the DETP runs' points by other geometry, as `detp irradiance
    /// --near-paths` (auto, N, or 0 for DETP alone); timed into each run's seconds.
    #[arg(long, value_name = "auto|N", default_value = "auto", value_parser = parse_near_paths)]
    near_paths: NearPathCount,
    /// Where to write the results.
    #[arg(long, value_name = "DIR", default_value = "compare")]
    out_dir: PathBuf,
    #[command(flatten)]
    load: LoadFlags,
}

fn parse_method(text: &str) -> Result<detp::estimate::MethodChoice, String> {
    if text == "auto" {
        Ok(detp::estimate::MethodChoice::Auto)
    } else {
        text.parse().map(detp::estimate::MethodChoice::Fixed)
    }
}

/// `--direct`: shadow-rays or detp.
fn parse_direct(text: &str) -> Result<detp::estimate::DirectMode, String> {
    match text {
        "shadow-rays" => Ok(detp::estimate::DirectMode::ShadowRays),
        "detp" => Ok(detp::estimate::DirectMode::Detp),
        _ => Err(format!(
            "'{text}' is not a direct-light mode: shadow-rays or detp"
        )),
    }
}

/// `--direct-samples`: auto or a count.
fn parse_direct_samples(text: &str) -> Result<detp::estimate::direct::DirectSamples, String> {
    if text == "auto" {
        return Ok(detp::estimate::direct::DirectSamples::Auto);
    }
    match parse_count(text) {
        Ok(n) if (1..=1 << 20).contains(&n) => {
            Ok(detp::estimate::direct::DirectSamples::Fixed(n as u32))
        }
        _ => Err(format!(
            "'{text}' is not a sample count: give 1 to 1048576, or auto"
        )),
    }
}

/// `--clip`: on or off.
fn parse_switch(text: &str) -> Result<bool, String> {
    match text {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("'{text}': give on or off")),
    }
}

fn parse_q(text: &str) -> Result<f32, String> {
    let q: f32 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if q > 0.0 && q < 1.0 {
        Ok(q)
    } else {
        Err(format!("Q must lie strictly between 0 and 1, not {text}"))
    }
}

fn parse_positive(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
        _ => Err(format!("'{text}' is not a positive number")),
    }
}

#[derive(clap::Args, Debug, Clone, PartialEq)]
struct LoadFlags {
    /// Let buffer URIs point outside the scene's folder (absolute or ../ paths).
    #[arg(long)]
    allow_external_files: bool,
    #[command(flatten)]
    light: LightFlags,
}

impl LoadFlags {
    /// Files inside the scene's folder only, with this light added.
    fn local(light: LightFlags) -> LoadFlags {
        LoadFlags {
            allow_external_files: false,
            light,
        }
    }
}

/// Default `--sun` irradiance, W/m² on a surface facing the sun: about clear-sky noon
/// sunlight at sea level.
const DEFAULT_SUN_IRRADIANCE: f32 = 1000.0;

/// Light added to a scene, for scenes that carry none (or to add to their own).
#[derive(clap::Args, Debug, Clone, PartialEq)]
struct LightFlags {
    /// Add a sun: a directional light from AZIMUTH degrees (0 = the sun stands towards −Z,
    /// glTF's forward; 90 = towards +X; 180 = towards +Z; 270 = towards −X) and ELEVATION
    /// degrees above the horizontal XZ plane (more than 0, at most 90 = straight overhead;
    /// +Y is up), giving IRRADIANCE W/m² on a surface facing it (default 1000, grey).
    /// A horizontal surface receives IRRADIANCE × sin(ELEVATION).
    #[arg(long, value_name = "AZIMUTH,ELEVATION[,IRRADIANCE]", value_parser = parse_sun, allow_hyphen_values = true)]
    sun: Option<SunFlag>,
    /// Add a uniform sky: RADIANCE W/(m²·sr) (grey, more than 0) from every direction
    /// above the horizon (the XZ plane; none from below). Its light enters from outside
    /// the scene's bounds; an open horizontal surface receives π × RADIANCE W/m². In
    /// pictures, rays that leave the scene upwards show it.
    #[arg(long, value_name = "RADIANCE", value_parser = parse_sky, allow_hyphen_values = true)]
    sky: Option<f32>,
}

/// `--sun AZIMUTH,ELEVATION[,IRRADIANCE]`: degrees, degrees, W/m².
#[derive(Debug, Clone, Copy, PartialEq)]
struct SunFlag {
    azimuth: f32,
    elevation: f32,
    irradiance: f32,
}

fn parse_sun(text: &str) -> Result<SunFlag, String> {
    let usage = "give AZIMUTH,ELEVATION[,IRRADIANCE] in degrees, degrees and W/m² (e.g. 135,40 or 135,40,800)";
    let numbers = text
        .split(',')
        .map(|part| part.trim().parse::<f32>())
        .collect::<Result<Vec<f32>, _>>()
        .map_err(|_| format!("'{text}' is not a list of numbers: {usage}"))?;
    let (azimuth, elevation, irradiance) = match numbers[..] {
        [a, e] => (a, e, DEFAULT_SUN_IRRADIANCE),
        [a, e, i] => (a, e, i),
        _ => return Err(format!("'{text}' has {} numbers: {usage}", numbers.len())),
    };
    if !(azimuth.is_finite() && elevation.is_finite() && irradiance.is_finite()) {
        return Err(format!(
            "'{text}' holds a number that is not finite: {usage}"
        ));
    }
    if !(elevation > 0.0 && elevation <= 90.0) {
        return Err(format!(
            "elevation {elevation}° is not above the horizon: give more than 0 and at most 90 degrees"
        ));
    }
    if irradiance <= 0.0 {
        return Err(format!("irradiance {irradiance} W/m² is not positive"));
    }
    Ok(SunFlag {
        azimuth,
        elevation,
        irradiance,
    })
}

fn parse_sky(text: &str) -> Result<f32, String> {
    match text.trim().parse::<f32>() {
        Ok(l) if l.is_finite() && l > 0.0 => Ok(l),
        _ => Err(format!(
            "'{text}' is not a radiance: give a positive number of W/(m²·sr)"
        )),
    }
}

/// Counts written as integers or in scientific notation (`1e6`).
fn parse_count(text: &str) -> Result<u64, String> {
    if let Ok(n) = text.parse::<u64>() {
        return Ok(n);
    }
    let x: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a count"))?;
    if x >= 0.0 && x.fract() == 0.0 && x < 1.8e19 {
        Ok(x as u64)
    } else {
        Err(format!("'{text}' is not a whole non-negative count"))
    }
}

/// `500MB`, `4GiB`, `1e9` (bytes) or `50%` of the machine's memory.
fn parse_memory(text: &str) -> Result<u64, String> {
    let t = text.trim();
    if let Some(p) = t.strip_suffix('%') {
        let share: f64 = p
            .trim()
            .parse()
            .map_err(|_| format!("'{text}' is not a percentage"))?;
        let total = detp::detp::memory::machine_memory_bytes()
            .ok_or("the machine's memory is unknown; give bytes")?;
        return Ok((total as f64 * share / 100.0) as u64);
    }
    let units = [
        ("KiB", 1u64 << 10),
        ("MiB", 1 << 20),
        ("GiB", 1 << 30),
        ("TiB", 1 << 40),
        ("KB", 1_000),
        ("MB", 1_000_000),
        ("GB", 1_000_000_000),
        ("TB", 1_000_000_000_000),
        ("B", 1),
    ];
    let (number, scale) = units
        .iter()
        .find_map(|(u, s)| t.strip_suffix(u).map(|n| (n.trim(), *s)))
        .unwrap_or((t, 1));
    let x: f64 = number
        .parse()
        .map_err(|_| format!("'{text}' is not a size (500MB, 4GiB, 50%)"))?;
    if !(x.is_finite() && x > 0.0) {
        return Err(format!("'{text}' is not a positive size"));
    }
    Ok((x * scale as f64) as u64)
}

/// Refuses an allocation estimated above the limit, saying what to change.
pub fn check_memory(what: &str, bytes: f64, limit: u64, advice: &str) -> Result<(), Failure> {
    detp::estimate::check_memory(what, bytes, limit, advice).map_err(Failure::from)
}

impl From<detp::estimate::EstimateError> for Failure {
    fn from(e: detp::estimate::EstimateError) -> Failure {
        match e {
            detp::estimate::EstimateError::Input(m) => Failure::Input(m),
            detp::estimate::EstimateError::Internal(m) => Failure::Internal(m),
        }
    }
}

/// A failure with the exit status it maps to.
pub enum Failure {
    /// Bad input: status 2.
    Input(String),
    /// Internal failure: status 1.
    Internal(String),
}

/// The command line as `detp` parses it and as its man pages and completions describe it.
fn command_line() -> clap::Command {
    // clap's own version flag, with a help that says what this one prints.
    Cli::command().disable_version_flag(true).arg(
        clap::Arg::new("version")
            .short('V')
            .long("version")
            .action(clap::ArgAction::Version)
            .help(
                "Print the version, the Embree version detp is linked against, the SIMD \
                 width Embree uses on this CPU, and the Embree version the bindings were \
                 generated from",
            ),
    )
}

pub fn run() -> i32 {
    let mut command = command_line();
    // Only a version request pays for starting an Embree device to describe it.
    if std::env::args_os().any(|a| a == "--version" || a == "-V") {
        command = command.version(version_text());
    }
    let cli = match Cli::from_arg_matches(&command.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    if let Some(threads) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
        {
            eprintln!("detp: cannot start {threads} threads: {e}");
            return 1;
        }
    }
    BVH_QUALITY.get_or_init(|| cli.bvh_quality);
    let memory_limit = cli
        .max_memory
        .unwrap_or_else(detp::detp::memory::default_limit_bytes);
    let argv: Vec<String> = std::env::args().collect();
    match execute(cli.command, memory_limit, &argv) {
        Ok(()) => 0,
        Err(Failure::Input(message)) => {
            eprintln!("detp: {message}");
            2
        }
        Err(Failure::Internal(message)) => {
            eprintln!("detp: internal error: {message}");
            1
        }
    }
}

/// What `detp --version` prints after the name: detp's version, the linked Embree's
/// version and the SIMD width its kernels use on this CPU, and the Embree version the
/// bindings were generated from.
fn version_text() -> String {
    use detp::embree::Device;
    let embree = match Device::new() {
        Ok(device) => {
            let simd = match device.simd_width() {
                Some(width) => format!("{width}-wide SIMD (native ray packets of {width})"),
                None => "no native ray packets".into(),
            };
            format!(
                "Embree {} (linked library), {simd}",
                device.version_string()
            )
        }
        Err(e) => format!("Embree: cannot start a device ({e})"),
    };
    format!(
        "{}\n{embree}\nbindings generated from the Embree {} headers",
        env!("CARGO_PKG_VERSION"),
        Device::bindings_version_string()
    )
}

/// Runs one command (from the command line `argv`, or a job of `detp batch`).
fn execute(command: Command, memory_limit: u64, argv: &[String]) -> Result<(), Failure> {
    execute_sharded(command, memory_limit, argv, None)
}

/// [`execute`]; with `merged`, an `irradiance` or `render` command takes its estimate
/// from these parts instead of computing it (`detp merge`).
fn execute_sharded(
    command: Command,
    memory_limit: u64,
    argv: &[String],
    merged: Option<irradiance::Merged>,
) -> Result<(), Failure> {
    let sharding = |e: &EstimationFlags| match merged {
        Some(m) => Ok(irradiance::Sharding::Merge(m)),
        None => e.sharding(argv),
    };
    match command {
        Command::Merge(f) => merge::run(
            &merge::MergeArgs {
                parts: f.parts,
                out: f.out,
                stats: f.stats,
                preview: f.preview,
                check: f.check,
            },
            memory_limit,
        ),
        Command::Batch { jobs, results } => batch::run(&jobs, results.as_deref(), memory_limit),
        Command::Info { scene, load } => commands::info(&scene, &load),
        Command::Trace {
            scene,
            photons,
            seed,
            max_bounces,
            out,
            load,
        } => commands::trace(
            &scene,
            photons,
            seed,
            max_bounces,
            &out,
            &load,
            memory_limit,
        ),
        Command::Compare(f) => compare::run(&compare::CompareArgs {
            points: match (f.points, f.vertices, f.samples) {
                (Some(path), _, _) => Some(irradiance::PointSource::Csv(path)),
                (None, true, _) => Some(irradiance::PointSource::Vertices),
                (None, false, Some(n)) => Some(irradiance::PointSource::Samples(n as usize)),
                (None, false, None) => None,
            },
            scene: f.scene,
            reference: f.reference,
            reference_spp: f.reference_spp.clamp(1, u64::from(u32::MAX)) as u32,
            settings: detp::report::compare::CompareSettings {
                methods: f.methods,
                photons: f.photons,
                radii: f.radius,
                q_values: f.q,
                k_values: f.k,
                spp: f
                    .spp
                    .into_iter()
                    .filter(|&n| n > 0)
                    .map(|n| n.min(u64::from(u32::MAX)) as u32)
                    .collect(),
                timing_points: f.timing_points as usize,
                at_error: Some(f.at_error),
                seed: f.seed,
                max_bounces: 100,
                memory_limit,
                near_paths: f.near_paths,
            },
            out_dir: f.out_dir,
            load: f.load,
        }),
        Command::Reference(f) => reference::run(
            &f.scene,
            &match (f.points, f.vertices, f.samples) {
                (Some(path), _, _) => irradiance::PointSource::Csv(path),
                (None, true, _) => irradiance::PointSource::Vertices,
                (None, false, n) => irradiance::PointSource::Samples(n.unwrap_or(0) as usize),
            },
            &detp::reference::ReferenceSettings {
                spp: f.spp.clamp(1, u64::from(u32::MAX)) as u32,
                max_spp: f
                    .max_spp
                    .unwrap_or(f.spp.saturating_mul(16))
                    .clamp(1, u64::from(u32::MAX)) as u32,
                tail_limit: f.tail_limit,
                seed: f.seed,
                max_depth: f.max_depth,
            },
            &f.out,
            &f.load,
        ),
        Command::Irradiance(f) => f
            .out
            .clone()
            .into_iter()
            .map(irradiance::Output::from_path)
            .collect::<Result<Vec<_>, _>>()
            .and_then(|outputs| {
                irradiance::run(&irradiance::IrradianceArgs {
                    sharding: sharding(&f.estimation)?,
                    points: match (f.points, f.vertices, f.samples) {
                        (Some(path), _, _) => irradiance::PointSource::Csv(path),
                        (None, true, _) => irradiance::PointSource::Vertices,
                        (None, false, n) => {
                            irradiance::PointSource::Samples(n.unwrap_or(0) as usize)
                        }
                    },
                    scene: f.scene,
                    estimation: f.estimation.estimation(memory_limit),
                    outputs,
                    refine: f.refine,
                    stats: f.stats,
                    load: f.load,
                })
            }),
        Command::Render(f) => match f.exposure {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(Failure::Input(format!(
                "--exposure must be positive and finite, not {x}"
            ))),
            _ => render::run(&render::RenderArgs {
                sharding: sharding(&f.estimation)?,
                scene: f.scene,
                camera: f.camera,
                width: f.width,
                height: f.height,
                at_pixels: f.at_pixels,
                pixel_stride: f.pixel_stride,
                samples_side: f.spp.isqrt(),
                refine: f.refine,
                out: f.out,
                precision: if f.half {
                    detp::output::image::Precision::Half
                } else {
                    detp::output::image::Precision::Float
                },
                preview: f.preview,
                exposure: f.exposure,
                hit_points: f.hit_points,
                stats: f.stats,
                estimation: detp::estimate::Options {
                    // A picture's pixels are many and judged by eye: paths at a few hundred
                    // of them would cost the frame time and change nothing one can see.
                    near_paths: match f.estimation.near_paths {
                        NearPathCount::Auto => NearPathCount::Fixed(0),
                        n => n,
                    },
                    ..f.estimation.estimation(memory_limit)
                },
                load: f.load,
            }),
        },
        Command::Scene(SceneCommand::Tree {
            triangles,
            seed,
            out,
        }) => commands::scene_tree(triangles, seed, &out),
        Command::Scene(SceneCommand::Forest {
            trees,
            triangles_per_tree,
            seed,
            baked,
            out,
        }) => commands::scene_forest(
            &detp::generate::forest::ForestSettings {
                trees: trees as usize,
                triangles_per_tree: triangles_per_tree as usize,
                seed,
                baked,
            },
            &out,
        ),
        Command::Scene(SceneCommand::Cornell { out }) => commands::scene_cornell(&out),
        Command::Scene(SceneCommand::Room { out }) => commands::scene_room(&out),
        Command::Scene(SceneCommand::Dining { out }) => commands::scene_dining(&out),
        Command::Bench(BenchCommand::Irradiance {
            scene,
            photons,
            radius,
            every,
            methods,
            repeats,
            max_raw_tests,
            cap_seconds,
            octree_depth,
            parts_only,
            samples,
            clipped,
            rings,
            light,
        }) => bench::irradiance(&bench::IrradianceBench {
            scene,
            photons,
            radii: radius,
            every: every.into_iter().map(|k| k.max(1)).collect(),
            methods: methods.into_iter().filter(|m| m.is_detp()).collect(),
            repeats,
            max_raw_tests: max_raw_tests as f64,
            cap_seconds,
            octree_depth,
            parts_only,
            samples: samples.map(|n| n as usize),
            rings: if rings.is_empty() {
                vec![if clipped {
                    detp::estimate::AUTO_LEVELS
                } else {
                    1
                }]
            } else {
                rings.into_iter().map(|n| n as usize).collect()
            },
            clipped,
            light,
        }),
        Command::Bench(BenchCommand::Trace {
            scene,
            photons,
            repeats,
            light,
        }) => bench::trace(scene.as_deref(), photons, repeats, &light),
        Command::Completions { shell } => {
            assets::completions(shell, &mut std::io::stdout().lock());
            Ok(())
        }
        Command::GenerateAssets { out } => assets::generate(&out),
    }
}
