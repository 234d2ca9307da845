# Dining room: a dining table with chairs set with plates, glasses, bottles and bowls; a
# sideboard and a display shelf along the walls.
slug: dining_room
description: Dining room with a laid table, chairs, a sideboard and a display shelf.
room:
  size: [[3.8, 5.5], [3.5, 5.0], [2.5, 3.0]]
  floor:
    presets: [floor]
    textures: {wood: 3, tiles: 2, checker: 0.5}
    colors: [[0.5, 0.35, 0.22], [0.35, 0.25, 0.18], [0.65, 0.62, 0.58], [0.4, 0.4, 0.42]]
    scale: [0.3, 0.9]
  walls:
    presets: [painted_wall]
    textures: {plain: 3, stripes: 1, noise: 1}
    colors: [[0.85, 0.8, 0.7], [0.7, 0.55, 0.45], [0.75, 0.8, 0.75], [0.88, 0.88, 0.85]]
    scale: [0.15, 0.5]
  windows: {count: [0, 2], width: [1.0, 1.8], height: [1.0, 1.5], sill: [0.7, 0.9]}
furniture:
  - kind: dining_table
    count: 1
    chairs: [2, 6]
    holds_objects: 3.0
    top:
      presets: {wood: 2, diffuse_furniture: 1}
      textures: {wood: 2, plain: 1}
  - kind: cabinet
    name: sideboard
    count: [1, 2]
    size: [[1.2, 2.0], [0.42, 0.5], [0.8, 0.95]]
    holds_objects: 0.8
  - kind: shelf
    name: display
    count: [0, 1]
    size: [[0.8, 1.2], [0.35, 0.45], [1.5, 1.9]]
    levels: [3, 4]
    optional: true
    holds_objects: 0.5
lights:
  ceiling: [1, 2]
  ceiling_power: [50, 130]
  temperature: [2700, 4200]
  lamps: [0, 1]
  window_power: [80, 220]
objects:
  count: [10, 20]
  surfaces: [1, 2]
  classes: {T: 0.5, S: 0.3, D: 0.2}
  families: {plate: 3, wine_glass: 3, tumbler: 2, bowl: 2, bottle: 2, cup: 1, jar: 1, vase: 1,
             mug: 0.5, can: 0.5,
             glass_liquid: 2, knife: 1, fork: 1, spoon: 1, pet_bottle: 0.5}
  materials:
    T: {clear_glass: 4, thin_glass: 2, tinted_glass: 1.5, frosted_glass: 0.5, acrylic: 0.5}
    S: {glazed_ceramic: 3, silver: 1.5, polished_steel: 1.5, chrome: 1, gold: 0.5, copper: 0.5}
    D: {matte_ceramic: 3, wood: 1, plastic_matte: 0.5, paper: 0.3}
