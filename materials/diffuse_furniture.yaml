name: diffuse_furniture
cls: D
bsdf: diffuse
description: "Furniture surfaces (table tops, cabinets, shelves): painted, laminate or wood."
albedo: {hue: [0.0, 0.15], saturation: [0.0, 0.6], value: [0.2, 0.85]}
ir_albedo: [0.3, 0.7]
texture: {palette: wood, probability: 0.5}
