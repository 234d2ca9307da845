name: tinted_glass
cls: T
bsdf: dielectric
description: Coloured glass (green / brown / blue bottles, tinted vases); tint is the transmittance colour.
ior: [1.50, 1.53]
roughness: 0.0
tint: {hue: [0.0, 1.0], saturation: [0.2, 0.7], value: [0.55, 0.95]}
ir_albedo: [0.02, 0.05]
families: [bottle, vase, tumbler, jar, bowl, glass_liquid]
