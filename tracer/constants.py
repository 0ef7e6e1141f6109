"""Every tunable number of the tracer, named and documented in one place.

The scene format's defaults live in ``tracer.scene`` (they are part of the user-facing contract);
this module holds the numbers the kernels and the validation use.
"""
import math

# --- Ray spawning -----------------------------------------------------------------------------
#: A new ray starts this far off the surface, relative to the magnitude of the hit point (or of
#: the hit distance, whichever is larger). Relative, so it holds at any scene scale; 2^-32 is
#: ~10^6 float64 ulps: far above the rounding error of a hit point, far below anything visible.
SPAWN_OFFSET_REL = 2.0 ** -32

#: Closest-hit searches start with this distance ("no hit yet").
T_INFINITY = math.inf

# --- Sampling ---------------------------------------------------------------------------------
#: Largest float64 below 1: samples are clamped to [0, ONE_MINUS_EPSILON].
ONE_MINUS_EPSILON = 1.0 - 2.0 ** -53

#: Sample dimensions: 0 and 1 jitter the camera ray over the pixel; then each bounce owns a
#: fixed block, so dimension d means the same thing in every path (what makes Halton work).
DIM_PIXEL_X = 0
DIM_PIXEL_Y = 1
DIM_FIRST_BOUNCE = 2
DIMS_PER_BOUNCE = 8
#: Offsets inside a bounce block.
DIM_BSDF_U = 0        # direction, first coordinate
DIM_BSDF_V = 1        # direction, second coordinate
DIM_BSDF_CHOICE = 2   # reflect-or-refract at glass
DIM_ROULETTE = 3      # Russian roulette
DIM_LIGHT_U = 4       # light sample, first coordinate
DIM_LIGHT_V = 5       # (U and V share a dimension pair: the Sobol' sampler stratifies pairs)
DIM_LIGHT_CHOICE = 6  # which light next-event estimation samples

#: The thin lens's aperture pair (2D): the first dimension after every bounce block a path of
#: the scene's max_depth can use (DIM_FIRST_BOUNCE + max_depth * DIMS_PER_BOUNCE, even, so the
#: Sobol' sampler stratifies it as one pair). After them, so the pinhole's dimensions never
#: shift and no bounce of the same path shares it. (Halton falls back to pseudo-random past its
#: table, as for deep bounces.) The environment's NEE sample reuses DIM_LIGHT_U/V: a bounce
#: samples one light, the environment being one of them.
DIM_LENS_U = 0        # offsets from that first free dimension
DIM_LENS_V = 1
#: kernels.sampling.sample_pair reads the dimensions (d, d + 1) of an even d as one Sobol' pair.
_PAIR_STARTS = (DIM_PIXEL_X, DIM_FIRST_BOUNCE, DIMS_PER_BOUNCE, DIM_BSDF_U, DIM_LIGHT_U, DIM_LENS_U)
if any(d % 2 for d in _PAIR_STARTS):
    raise ValueError("a sample pair must start at an even dimension")

#: Halton uses one prime base per dimension for this many dimensions (~30 bounces); deeper
#: dimensions fall back to the pseudo-random sampler, as pbrt's Halton does past its table.
HALTON_DIMENSIONS = 256

#: The lecture's painterly sampler: two Halton sequences (bases 2 and 3) shared by every
#: dimension and every pixel. Correlated on purpose; biased; a look, not an estimator.
PAINTERLY_BASES = (2, 3)

# --- Russian roulette -------------------------------------------------------------------------
#: Paths never grow longer than this many segments unless the scene asks. With throughput
#: roulette an albedo-0.999 furnace loses 0.999^10000 = 5e-5 of its energy to this cap.
DEFAULT_MAX_DEPTH = 10_000


# --- Film ---------------------------------------------------------------------------------------
#: Columns of a path log row (tracer.replay): depth, object id, t, hit point (3), material
#: kind, throughput before scattering (3), radiance so far (3).
PATH_LOG_FIELDS = 13
#: How many invalid (NaN, Inf, negative) samples each tile records for replay.
INVALID_RECORDS_PER_TILE = 8

# --- Error metric -------------------------------------------------------------------------------
#: relMSE = mean (I - R)^2 / (R^2 + RELMSE_EPSILON), as in the issues and in Mitsuba's tools.
RELMSE_EPSILON = 0.01
#: Without a reference, the film estimates relMSE as mean Var / (R~^2 + eps), where R~ stands in
#: for the unknown converged image: max(3x3 median, ESTIMATE_BOX_WEIGHT x 5x5 box mean) of the
#: current image. The noisy image itself is no stand-in: a firefly inflates its own denominator
#: and hides its error (estimates 3-10x too low). Calibrated on the smallpaint room against the
#: Mitsuba reference: estimate / true error within 0.84-1.27 from 4 to 64 spp, every sampler,
#: path and nee (tests/tracer/test_convergence.py keeps it so).
ESTIMATE_MEDIAN_SIZE = 3
ESTIMATE_BOX_SIZE = 5
ESTIMATE_BOX_WEIGHT = 0.75

# --- Scene limits (validation) ------------------------------------------------------------------
#: Emission above this is rejected: its square (the film's second moment) must stay finite.
MAX_EMISSION = 1e100
#: Coordinates and radii beyond this magnitude are rejected: squares must stay finite.
MAX_COORDINATE = 1e100
#: An index of refraction above this is rejected.
MAX_IOR = 1e6
#: GGX alpha (roughness) above this is rejected: Mitsuba's range of useful widths ends near 1;
#: beyond it the distribution is ever flatter and single scattering loses most light.
MAX_ROUGHNESS = 10.0
#: Camera basis vectors closer to parallel than this (|sin| of the angle) are rejected.
MIN_CAMERA_SIN = 1e-9
#: Most triangles a scene may have (all its triangles, meshes and mesh files together), after
#: quads are split. Overridable by the environment variable named next to it: the error names
#: it. 2M triangles compile to ~0.3 GB per process (bytes per triangle: README).
MAX_TRIANGLES = 2_000_000
MAX_TRIANGLES_ENV = "PAINTFARM_MAX_TRIANGLES"
#: Most triangles one mesh file may hold.
MAX_FILE_TRIANGLES = 2_000_000
MAX_FILE_TRIANGLES_ENV = "PAINTFARM_MAX_FILE_TRIANGLES"
#: Mesh files larger than this are refused before they are parsed (a 2M-triangle binary PLY is
#: ~40 MB; an OBJ of that size ~150 MB).
MAX_MESH_FILE_BYTES = 256 << 20
MAX_MESH_FILE_BYTES_ENV = "PAINTFARM_MAX_MESH_FILE_BYTES"
#: Most texels an environment map may have (width x height). Overridable by the environment
#: variable named next to it (the error names it; the service's Settings.max_env_texels reads
#: the same variable). 16M texels (a 8192x2048 map) hold ~0.8 GB per process as float64 texels
#: and sampling tables (~48 bytes a texel), more than any sky a course needs.
MAX_ENV_TEXELS = 16 << 20
MAX_ENV_TEXELS_ENV = "PAINTFARM_MAX_ENV_TEXELS"
#: Environment map files larger than this are refused before they are decoded.
MAX_ENV_FILE_BYTES = 512 << 20
MAX_ENV_FILE_BYTES_ENV = "PAINTFARM_MAX_ENV_FILE_BYTES"
#: Environment map formats (suffixes) read by OpenImageIO: EXR and HDR hold linear radiance;
#: the 8-bit formats are sRGB-encoded and decoded to linear.
ENV_FILE_SUFFIXES = (".exr", ".hdr", ".png", ".jpg", ".jpeg")
ENV_LINEAR_SUFFIXES = (".exr", ".hdr")
#: Rec. 709 luminance weights: the environment's sampling density is proportional to them.
LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)
#: The environment's share of next-event estimation is chosen by power, estimated as
#: r^2 * integral of L over the sphere (= 4 pi r^2 x mean radiance; the power, in the light
#: table's units, of a sphere of radius r lit from all sides): r is the radius of the sphere
#: bounding the bounded objects and the camera, at least this (a scene of planes only).
ENV_MIN_SCENE_RADIUS = 1e-3
#: Aperture radius and focus distance are bounded like coordinates (squares stay finite).
MAX_APERTURE = 1e100

#: Mesh file formats (suffixes) read by trimesh.
MESH_FILE_SUFFIXES = (".obj", ".ply")

# --- Textures ---------------------------------------------------------------------------------
#: A texture's scale (each of su, sv) must have a magnitude in this range.
MIN_TEXTURE_SCALE = 1e-4
MAX_TEXTURE_SCALE = 1e8
#: Most image texels a scene may hold (all its images together); each takes 12 bytes (float32
#: RGB) in every worker. Overridable by the environment variable named next to it.
MAX_TEXELS = 64 << 20
MAX_TEXELS_ENV = "PAINTFARM_MAX_TEXELS"
#: Image files larger than this are refused before they are decoded.
MAX_IMAGE_FILE_BYTES = 256 << 20
MAX_IMAGE_FILE_BYTES_ENV = "PAINTFARM_MAX_IMAGE_FILE_BYTES"
#: Image formats (suffixes) read by OpenImageIO.
IMAGE_FILE_SUFFIXES = (".png", ".jpg", ".jpeg", ".exr", ".hdr", ".tif", ".tiff")

# --- Acceleration -------------------------------------------------------------------------------
#: Scenes with at least this many bounded objects (spheres + triangles) trace through a BVH;
#: below it the linear loop over every object is faster: the crossover lies between 32 and 64
#: objects (`bench/scaling.py --crossover-only`, README).
BVH_MIN_OBJECTS = 48
#: Binned SAH: candidate splits per node (pbrt-v4's 12 buckets) and the largest leaf.
BVH_BUCKETS = 12
BVH_MAX_LEAF = 4
#: Traversal stack depth. Binned SAH trees over <= MAX_TRIANGLES primitives stay far below it;
#: the builder refuses deeper trees (it splits degenerate clusters by count, which halves them).
BVH_STACK = 128
#: Slab test: the far distance of each box is enlarged by 1 + 2 gamma(3), gamma(n) = n u / (1 - n u)
#: with u = 2^-53, which bounds the rounding error of the slab computation (pbrt-v4, 6.8.2), so
#: a ray that meets a primitive is never culled by its box.
BVH_SLAB_GROWTH = 1.0 + 2.0 * (3 * 2.0 ** -53) / (1.0 - 3 * 2.0 ** -53)
#: And its near distance shrunk by as much: a primitive's computed hit may round below its box's
#: computed entry (triangles meeting at a vertex the box's corner is made of hit an ulp short of
#: it), and the box of the one with the lower id would be culled by the equal hit of another.
BVH_SLAB_SHRINK = 1.0 - 2.0 * (3 * 2.0 ** -53) / (1.0 - 3 * 2.0 ** -53)

# --- Display --------------------------------------------------------------------------------------
#: Default tile edge in pixels.
DEFAULT_TILE_SIZE = 32
#: PNG encoding (pixels are the same whatever these are): libpng's row filters "none" and "sub"
#: (0x08 | 0x10) at zlib level 1 encode a 256x256 preview in 5-7 ms against 14-20 ms for the
#: defaults (all five filters, level 6), for files 3-15% larger; the service encodes a preview
#: after every pass a viewer asks for, on the CPU its workers render with.
PNG_FILTERS = 0x08 | 0x10
PNG_COMPRESSION_LEVEL = 1

# --- Adaptive sampling (tracer.adaptive) ----------------------------------------------------------
#: A tile's variance is estimated only once every pixel of the film has taken at least this many
#: samples; until then passes are uniform. The (A - B)^2 / 4 estimator of an 8-sample pixel has
#: one degree of freedom per channel, but a tile sums ~1000 pixels, so its total is steady.
ADAPTIVE_MIN_SPP = 8
#: Every tile gets at least this fraction of the uniform pass's spp (and at least 1) in every
#: adaptive pass, so no tile's estimate freezes on an unlucky early variance estimate (a tile
#: whose first samples missed a caustic keeps looking for it) and its error estimate stays honest.
#: It also bounds the gain: a tile can never fall below this share of the uniform rate.
ADAPTIVE_FLOOR_FRACTION = 0.25
#: Adaptive sampling allocates over blocks of this many pixels square inside each tile (a tile
#: renders its blocks' sample ranges one kernel call each). Not finer: a block's count depends on
#: its own early samples, and the fewer pixels share that dependence the more the mean of a
#: firefly-heavy pixel is pulled down (a firefly raises its block's count, which dilutes it).
#: Room 256^2, 40 spp, z of the caustic quadrant's mean against Mitsuba (seeds 0, 1): uniform
#: -0.6, -0.6; blocks of 32: -0.6, -1.9; 16: -1.4, -2.4; 8: -5.5, -6.6 (README, "Adaptive sampling").
ADAPTIVE_BLOCK_SIZE = 32

# --- Embree (tracer.embree builds, tracer.kernels.embree traces) ----------------------------------
#: Environment variable that turns the Embree backend off ("off", "0", "false", "no"): triangles
#: then trace through the float64 BVH. Also how a broken install is simulated in the tests.
EMBREE_ENV = "PAINTFARM_EMBREE"
#: Environment variable naming a libembree4 to load instead of the one inside the embreex wheel.
EMBREE_LIBRARY_ENV = "PAINTFARM_EMBREE_LIBRARY"
#: Embree scenes a process keeps (the least recently used is released first): the same number as
#: the compiled scenes a worker keeps (workers.task.SCENE_CACHE_SIZE).
EMBREE_SCENES_KEPT = 4
#: A ray leaving a surface starts this far along itself, relative to the mesh's extent (its
#: largest rebased coordinate): 2^-17 is 128 float32 ulps of the extent, above the float32
#: rounding of Embree's hit distances, so the surface the ray leaves is not found again at
#: t ~ 0, and it scales with the mesh, so it holds at any scale (tests/tracer/test_embree.py
#: measures the self-hits it leaves: none). A concave neighbour nearer than this is skipped: a
#: gap of 1e-5 of the mesh's size in a corner.
EMBREE_TNEAR_REL = 2.0 ** -17
#: The box a ray is clipped to before it is handed to Embree (so a float32 origin far from the
#: mesh does not round its direction off target) is enlarged by this fraction of the extent.
EMBREE_BOX_MARGIN_REL = 2.0 ** -10
#: Embree's answer is checked in float64; a hit rejected there (the surface the ray leaves, or
#: behind the origin in float64) is searched past up to this many times.
EMBREE_MAX_RETRIES = 4
#: Meshes whose shortest triangle edge is below this fraction of the extent trace through the
#: float64 BVH: float32 (24 bits) resolves such a triangle with fewer than ~16 steps per edge.
EMBREE_MIN_EDGE_REL = 2.0 ** -20
#: Extents outside [2^-60, 2^60] trace through the float64 BVH: float32 squares of them would
#: leave its normal range (Embree drops coordinates above ~1.8e18 without an error).
EMBREE_MIN_EXTENT = 2.0 ** -60
EMBREE_MAX_EXTENT = 2.0 ** 60

# --- Compiling --------------------------------------------------------------------------------
#: Helpers' untyped IR kept by the inliner (tracer/kernels/inlining.py) per process, least
#: recently used dropped first: a variant needs ~50 (the room 45), most of them shared with every
#: other variant; a long-lived compile process keeps the last several variants' and no more.
UNTYPED_IR_KEPT = 512
