# Bedroom. Slug "bdrm": scene ids and support names become folder names and the D3RoMa HISS
# loader skips paths containing "bed", so neither the slug nor any support may contain it.
slug: bdrm
description: Bedroom with a double frame and nightstands, a dresser, a shelf and a desk.
room:
  size: [[3.2, 4.5], [3.2, 4.5], [2.4, 2.8]]
  floor:
    presets: {floor: 2, fabric: 1}
    textures: {wood: 2, noise: 2, plain: 1}
    colors: [[0.5, 0.38, 0.26], [0.62, 0.58, 0.52], [0.35, 0.3, 0.3], [0.45, 0.5, 0.55]]
    scale: [0.2, 0.8]
  walls:
    presets: [painted_wall]
    textures: {plain: 4, stripes: 1, noise: 1}
    colors: [[0.86, 0.8, 0.78], [0.75, 0.8, 0.85], [0.88, 0.86, 0.8], [0.65, 0.7, 0.62]]
    scale: [0.1, 0.4]
  windows: {count: [0, 2], width: [0.8, 1.4], height: [1.0, 1.3], sill: [0.8, 1.0]}
furniture:
  - kind: bed
    name: sleeper
    count: 1
    holds_objects: 0
  - kind: nightstand
    count: [1, 2]
    near: sleeper
    relation: side
    holds_objects: 1.5
  - kind: cabinet
    name: dresser
    count: [0, 1]
    size: [[0.8, 1.4], [0.45, 0.55], [0.75, 1.0]]
    optional: true
    holds_objects: 1.0
  - kind: shelf
    count: [0, 1]
    size: [[0.6, 1.0], [0.25, 0.35], [1.0, 1.6]]
    levels: [2, 4]
    optional: true
    holds_objects: 0.6
  - kind: desk
    count: [0, 1]
    size: [[0.9, 1.3], [0.5, 0.65], [0.72, 0.76]]
    chairs: [0, 1]
    optional: true
    holds_objects: 1.0
lights:
  ceiling: [1, 1]
  ceiling_power: [30, 90]
  temperature: [2700, 3800]
  lamps: [1, 2]
  lamp_power: [5, 25]
objects:
  count: [8, 14]
  surfaces: [1, 2]
  classes: {T: 0.45, S: 0.3, D: 0.25}
  families: {tumbler: 2, cup: 1.5, mug: 1.5, vase: 2, bottle: 1.5, jar: 1.5, box_object: 1.5,
             bowl: 1, can: 0.5, wine_glass: 0.5,
             pet_bottle: 1, glass_liquid: 1}
  materials:
    T: {clear_glass: 3, frosted_glass: 1, tinted_glass: 1, clear_plastic: 1.5, acrylic: 1}
    S: {chrome: 1, silver: 1, gold: 1, copper: 0.5, brushed_steel: 1, glazed_ceramic: 2}
    D: {matte_ceramic: 2, cardboard: 1, paper: 1, wood: 1, fabric: 0.5, plastic_matte: 1}
