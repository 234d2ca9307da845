name: acrylic
cls: T
bsdf: dielectric
description: Cast acrylic (PMMA), optically clear.
ior: [1.49, 1.50]
roughness: 0.0
tint: {grey: [0.97, 1.0]}
ir_albedo: [0.02, 0.05]
families: [box_object, tumbler, bowl, plate, cup, food_container]
