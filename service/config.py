"""One Settings class: every service setting, its default, and its PAINTFARM_* variable.

Command-line flags of `paintfarm serve` override the environment."""
from __future__ import annotations

import os
from pathlib import Path

from pydantic import BaseModel, Field


def _cpu_count() -> int:
    return os.cpu_count() or 1


class Settings(BaseModel):
    host: str = "127.0.0.1"
    port: int = 8000
    #: Local worker processes (ignored with a Dask scheduler). Default: one per core.
    workers: int = Field(default_factory=_cpu_count, ge=1)
    #: SQLite database and job files live here.
    data_dir: Path = Path("paintfarm-data")
    #: tcp://HOST:PORT of a Dask scheduler; None runs the embedded local pool.
    scheduler: str | None = None

    # Limits on what a job may ask for (422 beyond them; 413 for the body).
    max_pixels: int = 4096 * 4096
    max_spp: int = 1 << 20
    max_objects: int = 10_000
    max_body_bytes: int = 4 << 20
    #: An oversized body is read and dropped up to this many bytes before the 413, so clients
    #: that send the whole body before reading get the answer; beyond it the connection closes.
    max_drain_bytes: int = 64 << 20
    max_tile_size: int = 1024
    #: Most texels of a scene's environment map (width x height). The tracer reads the same
    #: variable, PAINTFARM_MAX_ENV_TEXELS, when it validates a scene (tracer.constants
    #: MAX_ENV_TEXELS holds the default); the error names it.
    max_env_texels: int = Field(16 << 20, ge=1)

    # Quotas of a student token (staff have none); `paintfarm token add` can set a token's own.
    #: Jobs queued or running at once (429 beyond).
    student_max_active_jobs: int = Field(4, ge=1)
    #: width x height x spp of one job (422 beyond: asking again cannot help).
    student_max_pixel_samples: int = Field(512 * 512 * 1024, ge=1)
    #: Render time (the tiles' own core-seconds) of the jobs a student created in the last 24 h.
    student_core_seconds_per_day: float = Field(4 * 3600.0, gt=0)
    #: Requests per second a student token may make on average, and the burst above it.
    student_requests_per_s: float = Field(20.0, gt=0)
    student_request_burst: int = Field(60, ge=1)

    #: GET /jobs pages: items per page unless ?limit= says, and the most ?limit= may ask.
    page_limit_default: int = Field(50, ge=1)
    page_limit_max: int = Field(500, ge=1)

    #: Progressive passes: the first has this many spp (a fast preview), each next one grows by
    #: pass_growth up to pass_max_spp.
    first_pass_spp: int = 1
    pass_growth: float = 2.0
    pass_max_spp: int = 64
    #: Tile edge when a job does not choose one.
    default_tile_size: int = 64
    #: Rays one tile task may trace (about a core-second): a heavy scene's passes are cut into
    #: smaller tiles and passes to fit, from a fixed probe of its rays per sample (workers.split).
    #: 4 million: about a core-second of the room's rays (docs/performance.md, "Time budgets").
    task_max_rays: int = Field(4_000_000, ge=1)
    #: At start-up, compile (or load) in the background the room's kernel (most course scenes
    #: use its features), then the universal kernel (any scene renders on it at once while its
    #: own compiles: tracer.specialise.UNIVERSAL), then the other built-in scenes'.
    prewarm: bool = True
    #: A job (width x height x spp) this large starts its scene's own kernel compile where the
    #: universal kernel renders it meanwhile; a smaller one stays on the universal kernel. The
    #: own compile takes one core 20-85 s and the universal kernel renders at 0.9-1.0x its speed
    #: (docs/performance.md, "The universal kernel"): on a short job the compile costs more than
    #: it saves. 32 Mi samples is about half a minute of the room on 2 cores; later jobs of the
    #: same feature set (a course's submissions) share the compile.
    own_kernel_min_samples: int = Field(32 << 20, ge=0)
    #: Niceness added to local worker processes: renders run at a lower CPU priority than the
    #: service process, so the API and the pass engine stay responsive while renders saturate
    #: the cores (0 turns it off; see docs/performance.md, "Worker niceness").
    worker_nice: int = Field(10, ge=0, le=19)
    #: Jobs rendering at once; more wait in the queue (their tiles share the pool fairly).
    max_running_jobs: int = 8
    #: GET /events (the web pages' live job list): a burst of changes within this many seconds
    #: becomes one event per job, and a comment line keeps an idle stream open this often.
    events_coalesce_s: float = Field(0.25, ge=0)
    events_keepalive_s: float = Field(15.0, gt=0)
    #: Denoised previews kept (one per job, film version and exposure; GET /jobs/{id}/denoised.png).
    denoise_cache_images: int = Field(64, ge=1)

    # Stopping (SIGTERM/SIGINT: systemd, docker stop, Kubernetes). deploy/ gives the service
    # more than their sum before it is killed hard (TimeoutStopSec, stop_grace_period).
    #: Seconds open HTTP connections (event streams) get to finish before they are closed.
    stop_connections_s: float = Field(0.3, ge=0)
    #: Seconds jobs, batches and pools get to stop once the connections are closed: running
    #: jobs keep what they landed (as for a restart), compiles and tiles in flight are
    #: abandoned. With stop_connections_s, the service exits within 2 s of the signal.
    stop_deadline_s: float = Field(1.2, gt=0)

    # Batches (service/course/submissions.py, service/course/batches.py): caps on what one upload may hold.
    #: Upload size of POST /batches (a zip of submissions); other bodies keep max_body_bytes.
    batch_max_upload_bytes: int = 256 << 20
    #: Submissions in one batch.
    batch_max_submissions: int = 1000
    #: Files (zip entries) in one batch.
    batch_max_entries: int = 20_000
    #: Uncompressed bytes of all of a batch's files together.
    batch_max_total_bytes: int = 1 << 30
    #: Uncompressed bytes of one file (a scene or a mesh).
    batch_max_file_bytes: int = 128 << 20
    #: A zip entry over 1 MiB that decompresses more than this many times its packed size is
    #: refused as a zip bomb (text scenes and meshes compress 3-20x).
    batch_max_compression_ratio: int = 200
    #: spp of a batch's reference render when it is given as a scene (--reference-scene).
    batch_reference_spp: int = 4096

    # A job posted with its files (POST /jobs as multipart: the scene and its files, or a zip of
    # the scene's folder; service/jobs/job_files.py), under the rules batches keep.
    #: Body size of a multipart POST /jobs (a JSON POST keeps max_body_bytes).
    job_max_upload_bytes: int = Field(64 << 20, ge=1)
    #: Files (file parts, or zip entries) one job may bring.
    job_max_files: int = Field(256, ge=1)
    #: Uncompressed bytes of all of a job's files together.
    job_max_total_bytes: int = Field(256 << 20, ge=1)
    #: Uncompressed bytes of one file of a job (a mesh, an image).
    job_max_file_bytes: int = Field(128 << 20, ge=1)
    #: A zip entry over 1 MiB that decompresses more than this many times its packed size is
    #: refused as a zip bomb (meshes and images compress 1-20x).
    job_max_compression_ratio: int = Field(200, ge=1)

    @classmethod
    def from_env(cls, **overrides) -> "Settings":
        values = {}
        for name in cls.model_fields:
            env = os.environ.get(f"PAINTFARM_{name.upper()}")
            if env is not None:
                values[name] = env
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)


# --- The request path (fixed sizes, not settings) ----------------------------------------------
#: The service process's GIL switch interval (Python's default is 5 ms). The event loop, the
#: request threads, the pass engines and the worker pool's supervisor share one GIL; a thread
#: that wakes (a tile came back and its worker waits for the next one; a POST's commit is
#: done) waits up to this long for a thread that is computing (an error estimate, a PNG
#: encode) to hand the GIL over. 1 ms keeps those waits short at little switching cost.
GIL_SWITCH_INTERVAL_S = 0.001
#: The service freezes what survives each full garbage collection, so the next walks only newer
#: objects (service/api/runtime.py); this often the freeze is lifted for one complete collection,
#: so that a reference cycle among long-lived objects is still reclaimed.
GC_UNFREEZE_S = 3600.0
#: Scenes whose compile warnings are remembered by the digest of their JSON
#: (service/jobs/scene_warnings.py): a scene sent again is not compiled again for them.
SCENE_WARNINGS_CACHE = 256

# --- Batch reports and grading (fixed presentation and metric choices, not settings) -----------
#: PSNR of two identical display images is infinite, which JSON cannot hold: they report this
#: instead. It lies above any finite PSNR of 8-bit images (one code off in one channel of a
#: 4096x4096 image scores ~125 dB), so a sort by PSNR still puts identical images first.
PSNR_IDENTICAL_DB = 200.0
#: HDR-FLIP picks its exposure range from the reference's luminance and exits the process when
#: the reference is (near) black: below this peak luminance the range is taken from the test
#: image instead (FLIP clamps the median at float32 epsilon, 1.19e-7; this keeps a margin).
FLIP_BLACK_LUMINANCE = 2.4e-7
#: Contact sheet: each cell is a THUMB_PX square thumbnail (aspect kept, centred) above a
#: label strip of three text lines (student id; status badge and score; FLIP, an early stop or
#: invalid samples), SHEET_COLUMNS cells per row.
THUMB_PX = 128
SHEET_COLUMNS = 6
SHEET_PADDING_PX = 8
SHEET_LABEL_PX = 54
SHEET_FONT_PX = 12
SHEET_TITLE_PX = 28
#: Fonts tried in order for labels (DejaVu draws Latin, Greek, Cyrillic, Arabic, Hebrew; .ci/run
#: installs fonts-dejavu-core); Pillow's own default font when none is found.
SHEET_FONTS = ("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
               "/usr/share/fonts/dejavu/DejaVuSans.ttf")
#: Badge colour (RGB) per submission status.
STATUS_COLOURS = {"done": (46, 139, 87), "invalid": (214, 120, 0), "failed": (200, 30, 45),
                  "canceled": (110, 110, 110), "queued": (70, 110, 190), "running": (70, 110, 190)}
#: Student ids longer than this (UTF-8 bytes) are cut, plus a hash, to name their output folder
#: (ext4 and most file systems allow 255 bytes per name).
MAX_DIRNAME_BYTES = 120

# --- Grading a student's own render: bias told from noise (service/course/bias.py) -----------
#: Blocks of this many pixels a side are tested on their own: large enough that a block mean
#: is near-normal at 4 spp (64 pixels x 4 samples), small enough that a local bias (one light,
#: one glass ball) is not averaged away by the rest of the image.
BIAS_BLOCK_PX = 8
#: The student's noise (when estimated from the image) is pooled over this many blocks a side
#: around each block, so a block that missed its share of fireflies is not judged by its own
#: (too small) spread.
BIAS_NOISE_POOL_BLOCKS = 3
#: Benjamini-Hochberg false discovery rate: a correct render fails with at most this probability.
BIAS_FALSE_ALARM = 0.001
#: Degrees of freedom of the reference's variance when the caller does not know them (a
#: reference has thousands of samples per pixel; Welch's df then follows the student's).
BIAS_MIN_REFERENCE_DOF = 1000.0
#: The student's estimated variance is never below this fraction of the residual's spread (when
#: the reference's own variance explains nearly all of it, the estimate would go to zero).
BIAS_VARIANCE_FLOOR = 0.05
#: spp at which paintfarm renders the reference of a student's own scene.
STUDENT_REFERENCE_SPP = 1024
#: PrairieLearn refuses a results.json over 1 MB: images are downscaled until the file is below
#: this (10^6 bytes, under either reading of "1 MB").
PRAIRIELEARN_MAX_BYTES = 1_000_000
#: Its images start at this many pixels on the longer side (halved while the file is too big).
PRAIRIELEARN_IMAGE_PX = 256
#: Integrity hints (service/course/integrity.py): scenes whose numbers agree once rounded to
#: this many decimals are near copies; renders closer than this relMSE to each other are closer
#: than two independent renders' noise allows (a 64 spp render of the room differs from another
#: seed's by about 1e-2).
INTEGRITY_ROUND_DIGITS = 1
INTEGRITY_RENDER_RELMSE = 1e-6
