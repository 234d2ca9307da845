name: clear_glass
cls: T
bsdf: dielectric
description: Clear soda-lime glass (drinking glasses, bottles, jars), smooth surfaces.
ior: [1.50, 1.53]
roughness: 0.0
tint: {grey: [0.96, 1.0]}
ir_albedo: [0.02, 0.05]
families: [cup, tumbler, wine_glass, bottle, jar, bowl, vase, plate, glass_liquid]
