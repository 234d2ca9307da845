name: glazed_ceramic
cls: S
bsdf: plastic
description: Glazed ceramic or porcelain; coloured diffuse body under a smooth glossy glaze (strong specular highlights).
albedo: {hue: [0.0, 1.0], saturation: [0.0, 0.6], value: [0.4, 0.95]}
ior: [1.50, 1.56]
roughness: [0.0, 0.05]
ir_albedo: [0.55, 0.85]
families: [mug, cup, bowl, plate, vase, jar]
