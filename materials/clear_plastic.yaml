name: clear_plastic
cls: T
bsdf: dielectric
description: Clear PET / polystyrene (water bottles, disposable cups, food boxes).
ior: [1.57, 1.59]
roughness: [0.0, 0.02]
tint: {grey: [0.95, 1.0]}
ir_albedo: [0.02, 0.06]
families: [bottle, cup, jar, box_object, bowl, tumbler, pet_bottle, food_container]
