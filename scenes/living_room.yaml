# Living room: a sofa facing a coffee table, a sideboard, shelves and side tables; decorative
# glassware, vases and bowls.
slug: living_room
description: Living room with sofa, coffee table, sideboard, bookshelf and side tables.
room:
  size: [[3.8, 5.5], [3.5, 5.0], [2.5, 3.0]]
  floor:
    presets: {floor: 2, wood: 1}
    textures: {wood: 3, noise: 2, tiles: 1}
    colors: [[0.45, 0.3, 0.18], [0.6, 0.45, 0.3], [0.3, 0.22, 0.15], [0.55, 0.55, 0.52]]
    scale: [0.3, 0.9]
  walls:
    presets: [painted_wall]
    textures: {plain: 4, stripes: 1, noise: 1}
    colors: [[0.85, 0.82, 0.75], [0.7, 0.72, 0.78], [0.8, 0.74, 0.65], [0.6, 0.65, 0.6]]
    scale: [0.2, 0.6]
  windows: {count: [1, 2], width: [1.0, 1.8], height: [1.0, 1.4], sill: [0.6, 0.9]}
furniture:
  - kind: sofa
    count: 1
    holds_objects: 0
  - kind: coffee_table
    count: 1
    near: sofa
    relation: front
    holds_objects: 1.5
    top:
      presets: {wood: 2, diffuse_furniture: 1}
  - kind: cabinet
    name: sideboard
    count: [1, 2]
    size: [[1.0, 1.8], [0.4, 0.5], [0.6, 0.9]]
    holds_objects: 1.0
  - kind: shelf
    count: [0, 2]
    levels: [3, 5]
    optional: true
    holds_objects: 0.6
  - kind: nightstand
    name: side_table
    count: [0, 2]
    near: sofa
    relation: side
    optional: true
    holds_objects: 0.5
lights:
  ceiling: [1, 2]
  ceiling_power: [40, 110]
  temperature: [2700, 4000]
  lamps: [0, 2]
  window_power: [80, 250]
objects:
  count: [8, 16]
  classes: {T: 0.45, S: 0.35, D: 0.2}
  families: {vase: 2, bowl: 2, wine_glass: 1.5, tumbler: 1.5, bottle: 1.5, cup: 1, mug: 1,
             jar: 1, plate: 0.5, can: 0.5, box_object: 1,
             glass_liquid: 1, pet_bottle: 0.5}
  materials:
    T: {clear_glass: 3, tinted_glass: 2, thin_glass: 1, frosted_glass: 1, acrylic: 1}
    S: {polished_steel: 1, chrome: 1.5, silver: 1, gold: 1, copper: 1, glazed_ceramic: 2}
    D: {matte_ceramic: 2, wood: 1, cardboard: 1, paper: 0.5, fabric: 0.5}
