name: frosted_glass
cls: T
bsdf: dielectric
description: Sand-blasted or acid-etched glass; rough dielectric (GGX alpha 0.1-0.3).
ior: [1.50, 1.53]
roughness: [0.1, 0.3]
tint: {grey: [0.90, 1.0]}
ir_albedo: [0.05, 0.15]
families: [tumbler, vase, jar, bottle, bowl]
