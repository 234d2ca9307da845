name: copper
cls: S
bsdf: conductor
description: Copper (mugs, pots, decorative ware), polished to satin.
conductor: Cu
roughness: [0.0, 0.15]
ir_albedo: [0.02, 0.06]
families: [mug, cup, bowl, vase, jar, pot]
