"""Integer codes the kernels dispatch on. Strings stop at compile time (tracer.compile)."""

# Object kinds
SHAPE_SPHERE = 0
SHAPE_PLANE = 1

# Material kinds
MAT_DIFFUSE = 0
MAT_MIRROR = 1
MAT_GLASS = 2
MAT_CONDUCTOR = 3    # smooth or rough (roughness > 0)
MAT_ROUGH_GLASS = 4  # glass with roughness > 0

# Fresnel
FRESNEL_EXACT = 0
FRESNEL_SCHLICK = 1

# Samplers
SAMPLER_RANDOM = 0
SAMPLER_HALTON = 1
SAMPLER_PAINTERLY = 2
SAMPLER_SOBOL = 3

# Diffuse sampling
DIFFUSE_COSINE = 0
DIFFUSE_UNIFORM = 1

# Russian roulette
ROULETTE_THROUGHPUT = 0
ROULETTE_FIXED = 1

# Integrators
INTEGRATOR_PATH = 0
INTEGRATOR_NEE = 1

# Indices into the float parameter vector handed to the kernel
P_CAM_POS = 0        # 3 values
P_CAM_RIGHT = 3      # 3 values: right * tan(fov/2)
P_CAM_UP = 6         # 3 values: up * tan(fov/2) * height/width
P_CAM_FORWARD = 9    # 3 values
P_RR_STOP = 12       # fixed roulette stop probability
P_LENS_RIGHT = 13    # 3 values: the camera's unit right vector * aperture radius (thin lens)
P_LENS_UP = 16       # 3 values: its unit up vector * aperture radius
P_FOCUS = 19         # focus distance, along the view direction (the focal plane's)
N_FLOAT_PARAMS = 20

# Indices into the integer parameter vector
I_WIDTH = 0
I_HEIGHT = 1
I_SAMPLER = 2
I_DIFFUSE = 3
I_RR_MODE = 4
I_RR_START = 5
I_MAX_DEPTH = 6
I_SEED_KEY = 7       # the scene seed, hashed (int64 bit pattern)
I_LENS_DIM = 8       # the first sample dimension of the thin lens's aperture pair
I_USES = 9           # USES_* bits: the features the universal kernel reads at run time
N_INT_PARAMS = 10

# Bits of iparams[I_USES] (integrator.scene_uses): what a scene's own variant has as constants
USES_NEE = 1          # Features.nee
USES_THIN_LENS = 2    # Features.thin_lens
USES_ENVIRONMENT = 4  # Features.environment
USES_LIGHT_POWER = 8  # lights chosen by power: Features.triangle_lights or .environment

#: Where the traversal stack sits in the kernels' geometry tuple (kernels.bvh.with_stack inserts
#: it): after the BVH's arrays (12-14) and Embree's frame and handles (15, 16); the environment's
#: arrays follow it (kernels.environment). Its tail is Embree's RTCRayHit (kernels.embree).
STACK_SLOT = 17
