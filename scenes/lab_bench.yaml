# Lab / workshop: workbenches along the walls with glass jars, bottles and beakers (tumblers),
# metal cans and boxes; a storage shelf and cabinets.
slug: lab
description: Laboratory / workshop with workbenches, a storage shelf and cabinets.
room:
  size: [[3.5, 5.5], [3.2, 5.0], [2.7, 3.2]]
  floor:
    presets: [floor]
    textures: {tiles: 2, noise: 2, plain: 1}
    colors: [[0.5, 0.52, 0.5], [0.35, 0.38, 0.4], [0.6, 0.6, 0.58], [0.3, 0.35, 0.3]]
    scale: [0.3, 0.6]
  walls:
    presets: [painted_wall]
    textures: {plain: 3, tiles: 1}
    colors: [[0.9, 0.9, 0.88], [0.8, 0.84, 0.86], [0.75, 0.75, 0.72]]
    scale: [0.1, 0.3]
  windows: {count: [0, 1], width: [1.0, 2.0], height: [0.8, 1.2], sill: [1.1, 1.3]}
furniture:
  - kind: workbench
    count: [1, 2]
    finish:
      presets: [diffuse_furniture]
      colors: [[0.4, 0.42, 0.45], [0.2, 0.3, 0.45], [0.6, 0.6, 0.6]]
      textures: [plain]
    top:
      presets: {diffuse_furniture: 2, wood: 1, brushed_steel: 1}
      colors: [[0.2, 0.2, 0.22], [0.85, 0.85, 0.85], [0.15, 0.25, 0.2]]
      textures: {plain: 3, noise: 1}
    holds_objects: 2.0
  - kind: shelf
    count: [0, 2]
    size: [[0.8, 1.2], [0.35, 0.45], [1.5, 2.0]]
    levels: [3, 5]
    optional: true
    holds_objects: 0.6
    finish:
      presets: {diffuse_furniture: 1, brushed_aluminium: 1}
  - kind: cabinet
    count: [0, 2]
    size: [[0.6, 1.2], [0.45, 0.6], [0.85, 0.95]]
    optional: true
    holds_objects: 0.6
  - kind: table
    count: [0, 1]
    size: [[1.0, 1.6], [0.7, 0.9], [0.85, 0.92]]
    place: center
    optional: true
    holds_objects: 1.0
lights:
  ceiling: [2, 4]
  ceiling_size: [[0.6, 1.2], [0.15, 0.4]]
  ceiling_power: [80, 180]
  temperature: [4000, 6000]
  lamps: [0, 1]
objects:
  count: [10, 20]
  classes: {T: 0.5, S: 0.3, D: 0.2}
  families: {jar: 3, bottle: 3, tumbler: 3, bowl: 1, can: 2, box_object: 2, cup: 1, vase: 0.5,
             plate: 0.5,
             pet_bottle: 1.5, food_container: 1.5, foil: 1, glass_liquid: 0.5}
  materials:
    T: {clear_glass: 4, clear_plastic: 2, frosted_glass: 1, tinted_glass: 1, acrylic: 1}
    S: {polished_steel: 2, brushed_steel: 2, brushed_aluminium: 2, chrome: 1, copper: 0.5}
    D: {plastic_matte: 2, cardboard: 2, rubber: 1, matte_ceramic: 1}
