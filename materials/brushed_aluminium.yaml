name: brushed_aluminium
cls: S
bsdf: conductor
description: Brushed aluminium (cans, bottles, kitchenware); measured Al constants, rough.
conductor: Al
roughness: [0.1, 0.3]
ir_albedo: [0.03, 0.08]
families: [can, bottle, cup, box_object, plate, foil, pot]
