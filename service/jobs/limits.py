"""The service's limits on what one scene may ask for: shared by /jobs and by batches, so a
submission is refused with exactly the words a posted job would get."""
from __future__ import annotations

from tracer import Scene, SceneError

from service.config import Settings


def scene_limits(scene: Scene, settings: Settings, prefix: str = "scene") -> list[str]:
    """One "field: rule" line per limit the scene exceeds (empty: within every limit)."""
    r = scene.render
    out = []
    if r.width * r.height > settings.max_pixels:
        out.append(f"{prefix}.render: {r.width}x{r.height} = {r.width * r.height} pixels exceeds the "
                   f"limit of {settings.max_pixels} (setting PAINTFARM_MAX_PIXELS)")
    if r.spp > settings.max_spp:
        out.append(f"{prefix}.render.spp: {r.spp} exceeds the limit of {settings.max_spp} "
                   f"(setting PAINTFARM_MAX_SPP)")
    if len(scene.objects) > settings.max_objects:
        out.append(f"{prefix}.objects: {len(scene.objects)} objects exceed the limit of "
                   f"{settings.max_objects} (setting PAINTFARM_MAX_OBJECTS)")
    return out


def scene_errors(err: SceneError, prefix: str = "scene") -> list[str]:
    """A scene's validation errors as the API words them: each field under ``scene.``."""
    return [f"{prefix}.{e}" if not e.startswith("(") else f"{prefix}: {e}" for e in err.errors]
