name: wood
cls: D
bsdf: diffuse
description: Natural or oiled wood with growth rings (a wood texture); wood is bright in near-IR.
albedo: {hue: [0.04, 0.1], saturation: [0.35, 0.75], value: [0.25, 0.7]}
ir_albedo: [0.45, 0.65]
texture: {palette: wood, probability: 1.0}
families: [bowl, box_object, plate, cup]
