name: cardboard
cls: D
bsdf: diffuse
description: Brown corrugated cardboard / kraft paper.
albedo: {hue: [0.07, 0.1], saturation: [0.35, 0.55], value: [0.45, 0.7]}
ir_albedo: [0.55, 0.75]
families: [box_object, cup]
