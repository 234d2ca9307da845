name: chrome
cls: S
bsdf: conductor
description: Chrome plating; near-perfect mirror with measured Cr constants.
conductor: Cr
roughness: [0.0, 0.01]
ir_albedo: [0.02, 0.05]
families: [cup, bowl, vase, can, bottle, jar, knife, fork, spoon]
