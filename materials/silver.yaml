name: silver
cls: S
bsdf: conductor
description: Silver / silver plate, polished.
conductor: Ag
roughness: [0.0, 0.05]
ir_albedo: [0.02, 0.05]
families: [cup, bowl, plate, vase, jar, knife, fork, spoon, pot]
