# Office: desks with chairs, a meeting table, filing cabinets and shelves; mugs, bottles, cans,
# tumblers and boxes.
slug: office
description: Office with desks, a meeting table, filing cabinets and shelves.
room:
  size: [[3.5, 5.5], [3.2, 5.0], [2.6, 3.0]]
  floor:
    presets: [floor]
    textures: {noise: 3, tiles: 1, plain: 1}
    colors: [[0.3, 0.32, 0.35], [0.4, 0.38, 0.36], [0.22, 0.25, 0.3], [0.5, 0.48, 0.45]]
    scale: [0.3, 0.6]
  walls:
    presets: [painted_wall]
    textures: {plain: 5, noise: 1}
    colors: [[0.88, 0.88, 0.86], [0.78, 0.8, 0.82], [0.85, 0.82, 0.76]]
  ceiling:
    presets: [painted_wall]
    colors: [[0.9, 0.9, 0.9]]
    textures: {plain: 2, tiles: 1}
    scale: [0.6, 1.2]
  windows: {count: [1, 2], width: [1.2, 2.0], height: [1.0, 1.4], sill: [0.85, 1.0]}
furniture:
  - kind: desk
    count: [1, 2]
    chairs: [0, 1]
    finish:
      presets: [diffuse_furniture]
      colors: [[0.85, 0.85, 0.85], [0.55, 0.42, 0.3], [0.25, 0.25, 0.27]]
      textures: {plain: 3, wood: 1}
  - kind: table
    name: meeting_table
    count: [0, 1]
    size: [[1.2, 1.8], [0.8, 1.0], [0.72, 0.76]]
    chairs: [0, 4]
    place: center
    optional: true
  - kind: cabinet
    name: filing
    count: [0, 2]
    size: [[0.45, 0.9], [0.45, 0.6], [0.7, 1.05]]
    optional: true
    holds_objects: 0.5
    finish:
      presets: [diffuse_furniture]
      colors: [[0.6, 0.62, 0.65], [0.3, 0.3, 0.32], [0.85, 0.85, 0.83]]
      textures: [plain]
  - kind: shelf
    count: [0, 2]
    levels: [3, 5]
    optional: true
    holds_objects: 0.5
lights:
  ceiling: [2, 4]
  ceiling_size: [[0.5, 1.2], [0.2, 0.6]]
  ceiling_power: [60, 150]
  temperature: [3500, 5500]
  lamps: [0, 1]
objects:
  count: [8, 16]
  classes: {T: 0.4, S: 0.35, D: 0.25}
  families: {mug: 3, cup: 2, tumbler: 2, bottle: 2, can: 2, box_object: 2, jar: 1, bowl: 0.5,
             vase: 0.5,
             pet_bottle: 1.5, glass_liquid: 0.5, food_container: 0.5, spoon: 0.5}
  materials:
    T: {clear_plastic: 3, clear_glass: 3, acrylic: 1, tinted_glass: 0.5}
    S: {brushed_aluminium: 3, polished_steel: 1, brushed_steel: 2, chrome: 1, glazed_ceramic: 2}
    D: {matte_ceramic: 2, cardboard: 2, paper: 1, plastic_matte: 2, rubber: 0.5}
