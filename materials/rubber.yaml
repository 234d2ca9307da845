name: rubber
cls: D
bsdf: diffuse
description: Black or dark rubber / carbon-filled plastic; carbon black absorbs near-IR (dark in the IR image too).
albedo: {grey: [0.02, 0.08]}
ir_albedo: [0.02, 0.1]
families: [box_object, jar, can, cup]
