"""BSDFs beyond the lecture's three (kernels/bsdf.py keeps diffuse, mirror and smooth glass).

One model per module, each in the local shading frame (z = the normal on the side the ray
arrives from), with Mitsuba 3's operation names: ``sample`` / ``eval`` / ``pdf``. Directions
are local unit 3-tuples; ``wo`` points back to where the ray came from (Mitsuba's ``si.wi``),
``wi`` is the scattered direction. ``eval`` returns f * |cos(wi)| (Mitsuba's convention), so
next-event estimation multiplies it by the light's radiance and divides by its pdf.

  microfacet.py  the GGX (Trowbridge-Reitz) distribution, Smith shadowing, visible-normal sampling
  conductor.py   exact conductor Fresnel with a complex IOR; smooth and rough (roughconductor)
  dielectric.py  rough dielectric (Walter et al. 2007, Mitsuba's roughdielectric)
"""
