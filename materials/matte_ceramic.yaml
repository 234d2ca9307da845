name: matte_ceramic
cls: D
bsdf: diffuse
description: Unglazed (bisque) ceramic or stoneware, matte.
albedo: {hue: [0.0, 0.15], saturation: [0.0, 0.35], value: [0.45, 0.9]}
ir_albedo: [0.5, 0.85]
families: [mug, cup, bowl, vase, plate, jar]
