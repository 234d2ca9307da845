name: plastic_matte
cls: D
bsdf: diffuse
description: Matte, opaque coloured plastic (PP / ABS); many dyes reflect strongly in near-IR.
albedo: {hue: [0.0, 1.0], saturation: [0.2, 0.9], value: [0.2, 0.9]}
ir_albedo: [0.2, 0.8]
families: [cup, bowl, box_object, bottle, jar, plate]
