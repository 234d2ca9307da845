name: fabric
cls: D
bsdf: diffuse
description: Woven textile (cloth, upholstery) with a procedural fabric texture.
albedo: {hue: [0.0, 1.0], saturation: [0.1, 0.8], value: [0.15, 0.8]}
ir_albedo: [0.3, 0.7]
texture: {palette: fabric, probability: 0.8}
families: [box_object]
