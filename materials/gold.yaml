name: gold
cls: S
bsdf: conductor
description: Gold / gold plating, polished to satin.
conductor: Au
roughness: [0.0, 0.1]
ir_albedo: [0.02, 0.05]
families: [cup, vase, bowl, plate]
