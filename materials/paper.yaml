name: paper
cls: D
bsdf: diffuse
description: White or off-white paper and paperboard (paper cups, cartons).
albedo: {hue: [0.05, 0.15], saturation: [0.0, 0.12], value: [0.75, 0.95]}
ir_albedo: [0.7, 0.9]
families: [cup, box_object]
