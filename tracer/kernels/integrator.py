"""The path integrator: follow a ray and you read the program (smallpaint's trace(), iterative).

This module is also the template of every specialised kernel. ``tracer.specialise`` writes a
copy with the feature block below set to the scene's features; Numba treats module globals as
compile-time constants, so a branch on an absent feature is deleted before code generation and
costs nothing. As written here (every flag on, RUNTIME_FEATURES) it is the universal kernel:
it renders any scene, the bits of the scene's own variant (scene_uses says how).

Scene data arrive as two tuples of arrays (see ``tracer.compile.CompiledScene``):
  geometry = (spheres[ns, 4] = centre, radius; sphere_material[ns]; sphere_light[ns] = index into
              lights or -1; planes[np, 4] = unit normal, offset; plane_material[np];
              lights[nl] = object id of each light (an emissive sphere or triangle);
              triangles[nt, 9] = three vertices; triangle_material[nt]; triangle_light[nt];
              light_cdf[nl], light_probability[nl] (choice by power), light_area[nl];
              bvh_bounds[nn, 6], bvh_nodes[nn, 3], bvh_prims[nb] (tracer.bvh);
              embree_frame[10], embree_handles[3] (tracer.embree; empty without Embree);
              inside the kernels also the BVH traversal stack, inserted by with_stack;
              then the environment's arrays, from ENV_FRAME on (kernels/environment.py); with
              an environment, light_cdf and light_probability have one more entry, last: its)
  materials = (kind[nm]; albedo[nm, 3] (a conductor's specular_reflectance); emission[nm, 3];
               ior[nm]; fresnel[nm]; emissive[nm]; roughness[nm]; conductor eta[nm, 3], k[nm, 3];
               and for textures (kernels/textures.py): the texture of each material's albedo
               [nm] (-1: none), texture params, texels, plane uv frames[np, 9], triangle uvs[nt, 6])
Object ids: sphere i is i, triangle k is ns + k, plane j is ns + nt + j.
"""
import math

import numpy as np

from .. import constants as C
from . import codes
from .bsdf import INV_PI, diffuse_pdf, fresnel_exact, fresnel_schlick, reflect, refract, sample_diffuse
from .bsdfs.conductor import fresnel_rgb
from .bsdfs.glossy import glossy_eval, glossy_sample
from .textures import plane_uv, sphere_uv, texture_value, triangle_uv
from .camera import camera_direction
from .environment import (ENV_CELL_PDF, ENV_COL_CDF, ENV_FRAME, ENV_ROW_CDF, ENV_ROW_COS,
                          ENV_TEXELS, env_pdf, env_radiance, env_sample)
from .lens import thin_lens_ray
from .jit import kernel
from .borrow import borrowed, keep_alive
from .bvh import bvh_closest, with_stack
from .embree import embree_first, embree_occluded, embree_resolve
from .lights import choose_light, cone_pdf, sample_cone, sphere_cone, triangle_light_pdf
from .sampling import pixel_key, sample_dim, sample_key, sample_pair
from .shapes import plane_distance, sphere_distance
from .triangles import ray_frame, triangle_distance, triangle_normal, triangle_point
from .vec import dot, fma, madd, max_abs, max_component, mul, mul_add, normalize, scale, sub

# --- features: tracer.specialise rewrites this block for each scene ---
HAS_SPHERES = True
HAS_PLANES = True
HAS_DIFFUSE = True
HAS_MIRROR = True
HAS_GLASS = True
HAS_EMISSION = True
HAS_NEE = True
HAS_TRIANGLES = True
HAS_BVH = True
HAS_TRIANGLE_LIGHTS = True
HAS_THIN_LENS = True
HAS_ENVIRONMENT = True
HAS_EMBREE = True
HAS_CONDUCTOR = True
HAS_ROUGH_GLASS = True
HAS_CHECKERBOARD = True
HAS_IMAGES = True
#: The universal variant: every flag above on, the scene's own read at run time (scene_uses).
RUNTIME_FEATURES = True
# --- end features ---
HAS_TEXTURES = HAS_CHECKERBOARD or HAS_IMAGES

INF = math.inf


@kernel
def scene_uses(iparams):
    """(next-event estimation, the thin lens, the environment, lights chosen by power) for this
    scene. A variant of the scene's own has them as constants (the feature block; this returns
    True for each, and every use is `HAS_X and use_x`, so LLVM folds it away). The universal
    variant (RUNTIME_FEATURES) has every flag on and reads the scene's own from the USES_* bits
    of iparams, so it computes for each scene exactly what the scene's variant computes."""
    if RUNTIME_FEATURES:
        bits = iparams[codes.I_USES]
        return ((bits & codes.USES_NEE) != 0, (bits & codes.USES_THIN_LENS) != 0,
                (bits & codes.USES_ENVIRONMENT) != 0, (bits & codes.USES_LIGHT_POWER) != 0)
    return True, True, True, True


@kernel
def traced_by(geometry):
    """(the BVH, Embree): whether the scene's spheres and triangles go through the BVH and its
    triangles through Embree. The universal variant reads it off the arrays, which are empty
    for a scene without them (tracer.compile); a scene's own variant knows (scene_uses says
    why it returns True)."""
    if RUNTIME_FEATURES:
        return geometry[13].shape[0] > 0, geometry[16].shape[0] > 0
    return True, True
LOG_FIELDS = C.PATH_LOG_FIELDS


@kernel
def closest_hit(geometry, o, d, leaving, inward):
    """(t, id) of the closest hit, id -1 on a miss.

    ``leaving`` is the surface the ray starts on. Every shape is convex or flat, so a ray cannot
    meet the surface it leaves again, except a sphere it enters, and then only at the far root.
    Skipping that surface instead of requiring t > epsilon is what keeps self-intersection away
    at any scale. With Embree (HAS_EMBREE) triangles are its: kernels.embree says how it keeps
    float64's answer.
    """
    t_best, hit, prim, t32 = closest_hit_begin(geometry, o, d, leaving, inward)
    return closest_hit_end(geometry, o, d, leaving, t_best, hit, prim, t32)


@kernel
def closest_hit_begin(geometry, o, d, leaving, inward):
    """closest_hit up to Embree's first answer: (t, id) of the closest sphere, plane or (without
    Embree) triangle, and Embree's (primitive, float32 distance) not yet checked in float64
    (kernels.embree.embree_first); closest_hit_end finishes. What a caller does in between
    overlaps the memory latency of the check's triangle row."""
    spheres, planes, tris = geometry[0], geometry[3], geometry[6]
    ns = spheres.shape[0]
    nt = tris.shape[0]
    use_bvh, use_embree = traced_by(geometry)
    t_best = INF
    hit = -1
    if HAS_BVH and use_bvh:
        t_best, hit = bvh_closest(geometry, o, d, leaving, inward, ray_frame(d))
    else:
        if HAS_SPHERES:
            for i in range(ns):
                t = sphere_distance(spheres, i, o, d, leaving, inward)
                if t > 0.0 and t < t_best:
                    t_best = t
                    hit = i
        if HAS_TRIANGLES and not (HAS_EMBREE and use_embree):
            frame = ray_frame(d)
            for k in range(nt):
                if ns + k == leaving:
                    continue
                t = triangle_distance(tris, k, o, frame)
                if t < t_best:
                    t_best = t
                    hit = ns + k
    if HAS_PLANES:
        for j in range(planes.shape[0]):
            if ns + nt + j == leaving:
                continue
            t = plane_distance(planes[j, 0], planes[j, 1], planes[j, 2], planes[j, 3], o, d)
            if t < t_best:
                t_best = t
                hit = ns + nt + j
    prim, t32 = -1, 0.0
    if HAS_EMBREE and use_embree:
        prim, t32 = embree_first(geometry, o, d, leaving, t_best)
    return t_best, hit, prim, t32


@kernel
def closest_hit_end(geometry, o, d, leaving, t_best, hit, prim, t32):
    """closest_hit from closest_hit_begin's answer."""
    _, use_embree = traced_by(geometry)
    if HAS_EMBREE and use_embree:
        t, k = embree_resolve(geometry, o, d, leaving, t_best, prim, t32)
        if t < t_best or (t == t_best and k < hit):
            t_best = t
            hit = k
    return t_best, hit


@kernel
def light_visible(geometry, o, d, leaving, inward, target):
    """closest_hit(geometry, o, d, leaving, inward)[1] == target, without finding the closest
    hit: the target's own distance first, then the search stops at the first surface that would
    come before it (an any-hit test, as a shadow ray needs). The same answer bit for bit: a
    surface comes before the target if it is nearer, or as near with a lower id (closest_hit
    keeps the lower id on a tie), and it skips the same surfaces as closest_hit. (In the room
    most shadow rays reach the light, so the early stop gains little there; it pays where
    occluders are many.) A target of -1 is the environment: visible when nothing is hit."""
    use_bvh, use_embree = traced_by(geometry)
    decided = False
    visible = False
    if HAS_ENVIRONMENT and target < 0:
        pass  # closest_hit decides: the environment is visible where it finds nothing (-1)
    elif HAS_EMBREE and use_embree:
        decided, visible = embree_visible(geometry, o, d, leaving, inward, target)
    elif HAS_BVH and use_bvh:
        pass  # the BVH's traversal order decides which hits it meets first: keep its closest hit
    else:
        decided, visible = True, linear_visible(geometry, o, d, leaving, inward, target)
    # Where the any-hit test cannot decide, closest_hit does, from this one call site: an
    # inlined helper is compiled once per call site, and closest_hit is large (the universal
    # kernel, with closest_hit at seven sites, compiled in 502 s).
    if (HAS_ENVIRONMENT or HAS_EMBREE or HAS_BVH) and not decided:
        visible = closest_hit(geometry, o, d, leaving, inward)[1] == target
    return visible


@kernel
def linear_visible(geometry, o, d, leaving, inward, target):
    """light_visible over every object in turn (no BVH, no Embree)."""
    spheres, planes, tris = geometry[0], geometry[3], geometry[6]
    ns = spheres.shape[0]
    nt = tris.shape[0]
    if HAS_TRIANGLES:
        frame = ray_frame(d)
    if target < ns:
        t_target = sphere_distance(spheres, target, o, d, leaving, inward)
        visible = t_target > 0.0 and t_target < INF
    elif HAS_TRIANGLES:
        t_target = triangle_distance(tris, target - ns, o, frame)
        visible = target != leaving and t_target < INF
    else:
        t_target = INF
        visible = False
    if HAS_SPHERES:
        i = 0
        while visible and i < ns:
            if i != target:
                t = sphere_distance(spheres, i, o, d, leaving, inward)
                if t > 0.0 and (t < t_target or (t == t_target and i < target)):
                    visible = False
            i += 1
    if HAS_TRIANGLES:
        k = 0
        while visible and k < nt:
            if ns + k != leaving and ns + k != target:
                t = triangle_distance(tris, k, o, frame)
                if t < t_target or (t == t_target and ns + k < target):
                    visible = False
            k += 1
    if HAS_PLANES:
        j = 0
        while visible and j < planes.shape[0]:  # ids above every light's: a nearer plane blocks
            if ns + nt + j != leaving:
                if plane_distance(planes[j, 0], planes[j, 1], planes[j, 2], planes[j, 3], o,
                                  d) < t_target:
                    visible = False
            j += 1
    return visible


@kernel
def embree_visible(geometry, o, d, leaving, inward, target):
    """light_visible with triangles in Embree, as (decided, visible): spheres and planes decide
    in float64 as in closest_hit, then one rtcOccluded1 up to the target: nothing there, visible;
    something, and closest_hit decides (decided False). The same answer as
    closest_hit(...)[1] == target but where Embree's float32 puts a triangle within its rounding
    of the target's distance."""
    spheres, planes = geometry[0], geometry[3]
    ns = spheres.shape[0]
    nt = geometry[6].shape[0]
    use_bvh, _ = traced_by(geometry)
    t_best = INF
    hit = -1
    if HAS_BVH and use_bvh:
        t_best, hit = bvh_closest(geometry, o, d, leaving, inward, ray_frame(d))
    elif HAS_SPHERES:
        for i in range(ns):
            t = sphere_distance(spheres, i, o, d, leaving, inward)
            if t > 0.0 and t < t_best:
                t_best = t
                hit = i
    if HAS_PLANES:
        for j in range(planes.shape[0]):
            if ns + nt + j != leaving:
                t = plane_distance(planes[j, 0], planes[j, 1], planes[j, 2], planes[j, 3], o, d)
                if t < t_best:
                    t_best = t
                    hit = ns + nt + j
    if target < ns:
        t_target = t_best
        visible = hit == target
    else:
        t_target = triangle_distance(geometry[6], target - ns, o, ray_frame(d))
        if not t_target < INF or target == leaving:
            return False, False
        visible = t_target < t_best or (t_target == t_best and target < hit)
    if not visible:
        return True, False
    if not embree_occluded(geometry, o, d, leaving, t_target):
        return True, True
    # Something blocks: Embree cannot say whether it is the surface the ray leaves (met again at
    # a grazing angle), which closest_hit searches past.
    return False, False


@kernel
def spawn(p, n, t, towards):
    """A ray origin just off the surface at p (normal n), on the side of direction towards."""
    offset = C.SPAWN_OFFSET_REL * max(max_abs(p), t)
    return madd(p, n, offset if dot(towards, n) > 0.0 else -offset)


@kernel
def light_pdf(geometry, p, light_index, dist, d, n, by_power):
    """Solid-angle density with which next-event estimation picks the direction d from p to the
    light (which it meets at distance dist, where its normal is n, for a triangle); 0 if p is
    inside a spherical light. by_power: lights are chosen by power (scene_uses), else uniformly."""
    spheres, lights = geometry[0], geometry[5]
    s = lights[light_index]
    if HAS_TRIANGLE_LIGHTS:
        if s >= spheres.shape[0]:
            return triangle_light_pdf(geometry[10][light_index], geometry[11][light_index], dist,
                                      abs(dot(d, n)))
    _, _, omc = sphere_cone(p, spheres[s, 0], spheres[s, 1], spheres[s, 2], spheres[s, 3])
    if omc <= 0.0:
        return 0.0
    if (HAS_TRIANGLE_LIGHTS or HAS_ENVIRONMENT) and by_power:
        return cone_pdf(omc) * geometry[10][light_index]
    return cone_pdf(omc) / lights.shape[0]


@kernel
def light_sample(geometry, emissions, o, n, albedo, dmode, u_choice, u1, u2, mk, alpha, eta_c, k_c,
                 wo, eta_rel, by_power):
    """One light sample for next-event estimation at the point o (facing normal n) of a
    diffuse or rough surface of kind mk (for a rough one: GGX alpha, a conductor's eta_c and
    k_c, a dielectric's eta_rel = n(other side) / n(this side); wo back along the arriving ray;
    albedo: the reflectance that tints it; by_power: as light_pdf's). It takes the emission
    array alone, not the materials tuple: each array of a tuple a helper receives costs
    reference counting per call.
    Returns
    (direction wi, the light's object id, its contribution / throughput if nothing blocks wi,
    MIS-weighted against BSDF sampling with the power heuristic; ok False when the sample
    carries nothing and no shadow ray is needed).

    The shadow ray is the caller's (trace_tile): a helper that passes geometry on to another
    inlined helper makes Numba increment and decrement the reference count of every array of
    geometry and materials on each call (~45 atomic operations per bounce, not pruned by LLVM);
    one that only indexes it touches only the arrays it reads."""
    spheres, sphere_material, lights = geometry[0], geometry[1], geometry[5]
    ns = spheres.shape[0]
    nl = lights.shape[0]
    if (HAS_TRIANGLE_LIGHTS or HAS_ENVIRONMENT) and by_power:
        k = choose_light(geometry[9], u_choice)
    else:
        k = min(int(u_choice * nl), nl - 1)
    if HAS_ENVIRONMENT and k == nl:
        # The environment (the light id -1): a direction from the map's distribution.
        frame = geometry[ENV_FRAME]
        wi, p_env = env_sample(frame, geometry[ENV_ROW_CDF], geometry[ENV_ROW_COS],
                               geometry[ENV_COL_CDF], geometry[ENV_CELL_PDF], u1, u2)
        cos_l = dot(wi, n)
        p_light = geometry[10][k] * p_env
        sky = env_radiance(frame, geometry[ENV_TEXELS], wi[0], wi[1], wi[2])
        if (HAS_CONDUCTOR or HAS_ROUGH_GLASS) and mk != codes.MAT_DIFFUSE:
            fc, p_bsdf = glossy_eval(mk, alpha, eta_rel, eta_c, k_c, albedo, n, wo, wi)
            weight = p_light / (p_light * p_light + p_bsdf * p_bsdf) if p_light > 0.0 else 0.0
            f = scale(fc, weight)
        else:
            p_bsdf = diffuse_pdf(cos_l, dmode)
            weight = p_light / (p_light * p_light + p_bsdf * p_bsdf) if p_light > 0.0 else 0.0
            f = scale(albedo, INV_PI * cos_l * weight)
        return wi, -1, (f[0] * sky[0], f[1] * sky[1], f[2] * sky[2]), cos_l > 0.0 and p_light > 0.0
    s = lights[k]
    if HAS_TRIANGLE_LIGHTS and s >= ns:
        # A point uniform by area on the triangle, its density converted to solid angle.
        tris = geometry[6]
        tri = s - ns
        w = sub(triangle_point(tris, tri, u1, u2), o)
        dist = math.sqrt(dot(w, w))
        wi = scale(w, 1.0 / dist)
        cos_l = dot(wi, n)
        cos_light = abs(dot(wi, triangle_normal(tris, tri)))
        ok = cos_l > 0.0 and cos_light > 0.0
        p_light = triangle_light_pdf(geometry[10][k], geometry[11][k], dist, cos_light)
        m_light = geometry[7][tri]
    else:
        axis, _, omc = sphere_cone(o, spheres[s, 0], spheres[s, 1], spheres[s, 2], spheres[s, 3])
        wi = sample_cone(axis, omc, u1, u2)
        cos_l = dot(wi, n)
        ok = omc > 0.0 and cos_l > 0.0
        if (HAS_TRIANGLE_LIGHTS or HAS_ENVIRONMENT) and by_power:
            # Chosen by power among the lights (the sky among them): as light_pdf says.
            p_light = cone_pdf(omc) * geometry[10][k]
        else:
            p_light = cone_pdf(omc) / nl
        m_light = sphere_material[s]
    if (HAS_CONDUCTOR or HAS_ROUGH_GLASS) and mk != codes.MAT_DIFFUSE:
        # Lights on the side the ray arrived from only: a BSDF sample through a dielectric
        # carries its full weight (trace_tile sets no bsdf_pdf for it).
        fc, p_bsdf = glossy_eval(mk, alpha, eta_rel, eta_c, k_c, albedo, n, wo, wi)
        weight = p_light / (p_light * p_light + p_bsdf * p_bsdf)
        f = scale(fc, weight)
    else:
        p_bsdf = diffuse_pdf(cos_l, dmode)
        weight = p_light / (p_light * p_light + p_bsdf * p_bsdf)  # power-heuristic weight / p_light
        f = scale(albedo, INV_PI * cos_l * weight)
    emission = emissions[m_light]
    return wi, s, (f[0] * emission[0], f[1] * emission[1], f[2] * emission[2]), ok


@kernel
def trace_tile(fparams, iparams, geometry, materials, x0, y0, w, h, sample_start, sample_count,
               sum_a, sum_b, sum_sq, count, records, log, last):
    """Trace samples [sample_start, sample_start + sample_count) of every pixel of the tile and
    add them to the running sums (even sample indices to sum_a, odd to sum_b), in sample order.
    Invalid samples (NaN, Inf, negative) are dropped; the first records.shape[0] are written to
    records as (x, y, sample). Returns (rays traced, invalid samples).

    log: (n, LOG_FIELDS) array; the first n vertices of each path are written to it (for replay
    of a single sample); an empty one when rendering. last[:3]: the radiance of the last sample,
    valid or not (a replay's answer).

    The pixel and sample loops share this body with the path loop on purpose: Numba increments
    and decrements the reference count of every array an inlined helper receives, on each call.
    With the path in a helper called per sample (geometry, materials and their unpacked arrays)
    that was ~70 atomic operations per sample that LLVM's pruning did not remove; here they
    happen once per tile."""
    spheres, sphere_material, sphere_light, planes, plane_material = geometry[:5]
    tris, tri_material, tri_light = geometry[6], geometry[7], geometry[8]
    nt = tris.shape[0]
    kind, albedos, emissions, iors, fresnels, emissive = materials[:6]
    roughs, cond_etas, cond_ks = materials[6], materials[7], materials[8]
    mat_tex, tex_params, texels, plane_frames, tri_uvs = materials[9:14]
    width = iparams[codes.I_WIDTH]
    height = iparams[codes.I_HEIGHT]
    sampler = iparams[codes.I_SAMPLER]
    seed_hash = np.uint64(iparams[codes.I_SEED_KEY])
    dmode = iparams[codes.I_DIFFUSE]
    rr_mode = iparams[codes.I_RR_MODE]
    rr_start = iparams[codes.I_RR_START]
    rr_stop = fparams[codes.P_RR_STOP]
    use_nee, use_lens, use_env, by_power = scene_uses(iparams)
    # How many lights next-event estimation chooses among (as light_sample chooses): with one,
    # the choice needs no sample, and skipping the sampler's call changes no bit.
    if (HAS_TRIANGLE_LIGHTS or HAS_ENVIRONMENT) and by_power:
        light_choices = geometry[9].shape[0]
    else:
        light_choices = geometry[5].shape[0]
    ns = spheres.shape[0]
    rays = 0
    invalid = 0
    for j in range(h):
        py = y0 + j
        for i in range(w):
            px = x0 + i
            pix_key = pixel_key(seed_hash, py * width + px)
            for s in range(sample_start, sample_start + sample_count):
                smp_key = sample_key(pix_key, s)
                ux, uy = sample_pair(sampler, pix_key, smp_key, s, C.DIM_PIXEL_X)
                d = camera_direction(fparams, width, height, px + ux, py + uy)

                o = (fparams[codes.P_CAM_POS], fparams[codes.P_CAM_POS + 1],
                     fparams[codes.P_CAM_POS + 2])
                if HAS_THIN_LENS and use_lens:
                    lens_dim = iparams[codes.I_LENS_DIM]
                    lu, lv = sample_pair(sampler, pix_key, smp_key, s, lens_dim + C.DIM_LENS_U)
                    o, d = thin_lens_ray(fparams, o, d, lu, lv)
                throughput = (1.0, 1.0, 1.0)
                radiance = (0.0, 0.0, 0.0)
                leaving = -1
                inward = False
                # Density of the diffuse sample that made this ray; 0 after camera/specular.
                bsdf_pdf = 0.0
                # The n^2 radiance scaling of refraction, undone for roulette decisions: inside
                # glass the throughput drops by 1/n^2 only to come back on the way out (pbrt-v4's
                # etaScale).
                eta_scale = 1.0
                # A vertex's shadow ray is traced after the next ray's Embree query, while the
                # row of the triangle that query found loads (closest_hit_begin): the same
                # answer and the same order of sums as tracing it at once. Its arguments wait
                # here; one more turn of the loop than the path's depth traces the last one.
                nee_pending = False
                nee_o = o
                nee_wi = d
                nee_leaving = leaving
                nee_inward = inward
                nee_light = leaving
                nee_throughput = throughput
                nee_direct = radiance
                max_depth = iparams[codes.I_MAX_DEPTH]
                stop = False
                for depth in range(max_depth + 1):
                    dim = C.DIM_FIRST_BOUNCE + depth * C.DIMS_PER_BOUNCE
                    stop = stop or depth == max_depth

                    # Possibly terminate the path with Russian roulette.
                    if not stop and depth >= rr_start:
                        u = sample_dim(sampler, pix_key, smp_key, s, dim + C.DIM_ROULETTE)
                        if rr_mode == codes.ROULETTE_FIXED:
                            if u < rr_stop:
                                stop = True
                            else:
                                throughput = scale(throughput, 1.0 / (1.0 - rr_stop))
                        else:
                            q = min(1.0, max_component(throughput) * eta_scale)
                            if u >= q:
                                stop = True
                            else:
                                throughput = scale(throughput, 1.0 / q)

                    # Find the closest surface; a ray that leaves the scene carries nothing but
                    # the environment's radiance, weighted against its light sample.
                    if not stop:
                        rays += 1
                        t, hit, prim, t32 = closest_hit_begin(geometry, o, d, leaving, inward)
                    if nee_pending:
                        nee_pending = False
                        if light_visible(geometry, nee_o, nee_wi, nee_leaving, nee_inward,
                                         nee_light):
                            radiance = mul_add(nee_throughput, nee_direct, radiance)
                    if stop:
                        break
                    t, hit = closest_hit_end(geometry, o, d, leaving, t, hit, prim, t32)
                    if hit < 0:
                        if HAS_ENVIRONMENT and use_env:
                            sky = env_radiance(geometry[ENV_FRAME], geometry[ENV_TEXELS], d[0],
                                               d[1], d[2])
                            w_mis = 1.0
                            if HAS_NEE and use_nee and bsdf_pdf > 0.0:
                                p_light = geometry[10][geometry[5].shape[0]] * env_pdf(
                                    geometry[ENV_FRAME], geometry[ENV_TEXELS],
                                    geometry[ENV_COL_CDF], geometry[ENV_CELL_PDF], d[0], d[1], d[2])
                                w_mis = bsdf_pdf * bsdf_pdf / (bsdf_pdf * bsdf_pdf + p_light * p_light)
                            radiance = madd(radiance, mul(throughput, sky), w_mis)
                        break
                    p = madd(o, d, t)
                    if HAS_SPHERES and hit < ns:
                        m = sphere_material[hit]
                        # Normalise rather than divide by the radius (the lecture's shortcut): p
                        # is off the surface by rounding, a non-unit normal makes a non-unit
                        # reflected direction, and along a long chain of reflections inside glass
                        # that error compounds exponentially.
                        n = normalize(sub(p, (spheres[hit, 0], spheres[hit, 1], spheres[hit, 2])))
                    elif HAS_TRIANGLES and hit < ns + nt:
                        m = tri_material[hit - ns]
                        n = triangle_normal(tris, hit - ns)
                    else:
                        m = plane_material[hit - ns - nt]
                        pl = hit - ns - nt
                        n = (planes[pl, 0], planes[pl, 1], planes[pl, 2])

                    # Add emitted radiance, weighted against the light sample that could have
                    # found it.
                    if HAS_EMISSION and emissive[m]:
                        w_mis = 1.0
                        if HAS_NEE and use_nee and bsdf_pdf > 0.0:
                            li = -1
                            if hit < ns:
                                li = sphere_light[hit]
                            elif HAS_TRIANGLE_LIGHTS and hit < ns + nt:
                                li = tri_light[hit - ns]
                            if li >= 0:
                                p_light = light_pdf(geometry, o, li, t, d, n, by_power)
                                w_mis = bsdf_pdf * bsdf_pdf / (bsdf_pdf * bsdf_pdf
                                                               + p_light * p_light)
                        e = emissions[m]
                        radiance = madd(radiance, mul(throughput, (e[0], e[1], e[2])), w_mis)
                    if depth < log.shape[0]:
                        row = (float(depth), float(hit), t, p[0], p[1], p[2], float(kind[m]),
                               throughput[0], throughput[1], throughput[2], radiance[0],
                               radiance[1], radiance[2])
                        for k in range(LOG_FIELDS):
                            log[depth, k] = row[k]

                    # Scatter. nf is the normal on the side the ray arrived from.
                    entering = dot(d, n) < 0.0
                    nf = n if entering else scale(n, -1.0)
                    mk = kind[m]
                    glossy = (HAS_CONDUCTOR and mk == codes.MAT_CONDUCTOR) or (
                        HAS_ROUGH_GLASS and mk == codes.MAT_ROUGH_GLASS)
                    # The reflectance that tints the surface: its albedo, or its texture at p.
                    if HAS_TEXTURES and mat_tex[m] >= 0:
                        if HAS_SPHERES and hit < ns:
                            tu, tv = sphere_uv(spheres[hit, 0], spheres[hit, 1], spheres[hit, 2],
                                               spheres[hit, 3], p)
                        elif HAS_TRIANGLES and hit < ns + nt:
                            tu, tv = triangle_uv(tris, tri_uvs, hit - ns, p)
                        else:
                            tu, tv = plane_uv(plane_frames, hit - ns - nt, p)
                        refl = texture_value(tex_params, texels, mat_tex[m], tu, tv,
                                             HAS_CHECKERBOARD, HAS_IMAGES)
                    else:
                        a = albedos[m]
                        refl = (a[0], a[1], a[2])
                    # A rough surface's GGX alpha, a conductor's complex IOR, n(other side) /
                    # n(this side), and the direction back along the arriving ray.
                    if glossy:
                        ce, ck = cond_etas[m], cond_ks[m]
                        eta_c, k_c = (ce[0], ce[1], ce[2]), (ck[0], ck[1], ck[2])
                        alpha = roughs[m]
                        eta_rel = iors[m] if entering else 1.0 / iors[m]
                        wo = scale(d, -1.0)
                    else:
                        eta_c, k_c, alpha, eta_rel, wo = refl, refl, 0.0, 1.0, d
                    # Next-event estimation at diffuse and rough surfaces: one light sample and
                    # one shadow ray, from this one call site each for every material (light_
                    # visible says why).
                    if HAS_NEE and use_nee and (
                            (HAS_DIFFUSE and mk == codes.MAT_DIFFUSE and max_component(refl) > 0.0)
                            or (glossy and alpha != 0.0)):
                        o_light = spawn(p, nf, t, nf)
                        lu, lv = sample_pair(sampler, pix_key, smp_key, s, dim + C.DIM_LIGHT_U)
                        u_choice = 0.5
                        if light_choices > 1:
                            u_choice = sample_dim(sampler, pix_key, smp_key, s,
                                                  dim + C.DIM_LIGHT_CHOICE)
                        wi, light, direct, lit = light_sample(
                            geometry, emissions, o_light, nf, refl, dmode, u_choice, lu, lv, mk,
                            alpha, eta_c, k_c, wo, eta_rel, by_power)
                        if lit:
                            rays += 1
                            nee_pending = True
                            nee_o, nee_wi, nee_leaving, nee_inward = o_light, wi, hit, not entering
                            nee_light, nee_throughput, nee_direct = light, throughput, direct
                    if HAS_DIFFUSE and mk == codes.MAT_DIFFUSE:
                        albedo = refl
                        o = spawn(p, nf, t, nf)
                        bu, bv = sample_pair(sampler, pix_key, smp_key, s, dim + C.DIM_BSDF_U)
                        d, wfactor, pdf, _ = sample_diffuse(nf, bu, bv, dmode)
                        throughput = mul(throughput, scale(albedo, wfactor))
                        bsdf_pdf = pdf if HAS_NEE and use_nee else 0.0
                    elif HAS_MIRROR and mk == codes.MAT_MIRROR:
                        d = reflect(d, nf)
                        throughput = mul(throughput, refl)
                        o = spawn(p, n, t, d)
                        bsdf_pdf = 0.0
                    elif glossy:
                        spec = refl
                        if alpha == 0.0:
                            # A smooth conductor: a mirror tinted by the exact Fresnel term.
                            d = reflect(d, nf)
                            throughput = mul(throughput, mul(spec, fresnel_rgb(dot(wo, nf), eta_c, k_c)))
                            o = spawn(p, n, t, d)
                            bsdf_pdf = 0.0
                        else:
                            o = spawn(p, nf, t, nf)
                            bu, bv = sample_pair(sampler, pix_key, smp_key, s, dim + C.DIM_BSDF_U)
                            d, weight, pdf, refracted = glossy_sample(
                                mk, alpha, eta_rel, eta_c, k_c, spec, nf, wo, bu, bv,
                                sample_dim(sampler, pix_key, smp_key, s, dim + C.DIM_BSDF_CHOICE))
                            throughput = mul(throughput, weight)
                            bsdf_pdf = pdf if HAS_NEE and use_nee and not refracted else 0.0
                            if refracted:
                                eta_scale *= eta_rel * eta_rel  # as smooth glass's 1 / eta^2
                                o = spawn(p, n, t, d)
                    elif HAS_GLASS:
                        ior = iors[m]
                        eta = 1.0 / ior if entering else ior  # n_incident / n_transmitted
                        cos_i = -dot(d, nf)
                        if fresnels[m] == codes.FRESNEL_SCHLICK:
                            fr, cos_t = fresnel_schlick(cos_i, eta)
                        else:
                            fr, cos_t = fresnel_exact(cos_i, eta)
                        if sample_dim(sampler, pix_key, smp_key, s, dim + C.DIM_BSDF_CHOICE) < fr:
                            d = reflect(d, nf)
                        else:
                            d = normalize(refract(d, nf, eta, cos_i, cos_t))
                            # Radiance is n^2-scaled across the interface (pbrt's non-symmetric
                            # scattering).
                            throughput = scale(throughput, eta * eta)
                            eta_scale /= eta * eta
                        o = spawn(p, n, t, d)
                        bsdf_pdf = 0.0

                    # End paths that can carry nothing more: exact, every later term would be 0.
                    if max_component(throughput) <= 0.0:
                        stop = True
                    leaving = hit
                    inward = dot(d, n) < 0.0

                value = radiance
                for c in range(3):
                    last[c] = value[c]
                # Drop and record invalid samples: nothing non-finite or negative reaches the film.
                ok = True
                for c in range(3):
                    if not (value[c] >= 0.0 and value[c] < INF):
                        ok = False
                if not ok:
                    if invalid < records.shape[0]:
                        records[invalid, 0] = px
                        records[invalid, 1] = py
                        records[invalid, 2] = s
                    invalid += 1
                    continue
                half = sum_a if (s & 1) == 0 else sum_b
                for c in range(3):
                    half[j, i, c] += value[c]
                    sum_sq[j, i, c] = fma(value[c], value[c], sum_sq[j, i, c])
                count[j, i] += 1
    return rays, invalid


@kernel
def render_tile_kernel(fparams, iparams, geometry, materials, x0, y0, w, h, sample_start,
                       sample_count, sum_a, sum_b, sum_sq, count, records, log, last):
    """trace_tile on the geometry with its traversal stack. Returns (rays traced, invalid
    samples). Rendering passes an empty log; a replay (tracer.replay) passes a 1x1 tile, one
    sample and a log to write its path to, so a sample is replayed by the very kernel that
    rendered it, with no second compile of the path loop."""
    traced = with_stack(geometry)
    out = trace_tile(fparams, iparams, borrowed(traced), borrowed(materials), x0, y0, w, h,
                     sample_start, sample_count, sum_a, sum_b, sum_sq, count, records, log, last)
    keep_alive(traced)
    return out


@kernel
def closest_hits(geometry, origins, directions, t_out, id_out):
    """closest_hit for each row of origins and (unit) directions, from no surface."""
    owner = with_stack(geometry)
    traced = borrowed(owner)
    for r in range(origins.shape[0]):
        o = (origins[r, 0], origins[r, 1], origins[r, 2])
        d = (directions[r, 0], directions[r, 1], directions[r, 2])
        t_out[r], id_out[r] = closest_hit(traced, o, d, -1, False)
    keep_alive(owner)


@kernel
def shadow_rays(geometry, origins, directions, leaving, inward, targets, visible, closest):
    """For checks: light_visible and closest_hit's id for each row (origin, unit direction, the
    surface it leaves and whether it enters it, target object id)."""
    owner = with_stack(geometry)
    traced = borrowed(owner)
    for r in range(origins.shape[0]):
        o = (origins[r, 0], origins[r, 1], origins[r, 2])
        d = (directions[r, 0], directions[r, 1], directions[r, 2])
        visible[r] = light_visible(traced, o, d, leaving[r], inward[r], targets[r])
        closest[r] = closest_hit(traced, o, d, leaving[r], inward[r])[1]
    keep_alive(owner)
