name: floor
cls: D
bsdf: diffuse
description: "Floors: wooden boards, stone / ceramic tiles, carpet-like noise."
albedo: {hue: [0.02, 0.12], saturation: [0.15, 0.6], value: [0.15, 0.6]}
ir_albedo: [0.3, 0.6]
texture: {palette: floor, probability: 1.0}
