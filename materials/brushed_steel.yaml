name: brushed_steel
cls: S
bsdf: conductor
description: Brushed / satin stainless steel; rough mirror.
conductor: none
roughness: [0.08, 0.2]
specular: {grey: [0.5, 0.6]}
ir_albedo: [0.03, 0.08]
families: [cup, mug, bowl, bottle, can, jar, tumbler, knife, fork, spoon, pot]
