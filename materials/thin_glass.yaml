name: thin_glass
cls: T
bsdf: dielectric
description: Thin-walled borosilicate / crystal glassware rendered as a thin sheet (no refraction offset, two reflections per wall).
ior: [1.47, 1.52]
roughness: 0.0
tint: {grey: [0.97, 1.0]}
thin: true
ir_albedo: [0.02, 0.05]
families: [wine_glass, tumbler, cup, vase]
