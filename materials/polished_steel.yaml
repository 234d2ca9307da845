name: polished_steel
cls: S
bsdf: conductor
description: Polished stainless steel (~55-62% grey reflectance), a mirror scaled by specular.
conductor: none
roughness: [0.0, 0.02]
specular: {grey: [0.55, 0.62]}
ir_albedo: [0.02, 0.06]
families: [cup, mug, bowl, bottle, can, jar, plate, tumbler, vase, knife, fork, spoon, pot]
