name: painted_wall
cls: D
bsdf: diffuse
description: Emulsion-painted plaster wall or ceiling, mostly pale colours.
albedo: {hue: [0.0, 1.0], saturation: [0.0, 0.25], value: [0.55, 0.95]}
ir_albedo: [0.6, 0.9]
texture: {palette: wall, probability: 0.3}
