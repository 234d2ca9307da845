# Kitchen: counters and wall cabinets along the walls, an optional table; glass, metal and
# ceramic tableware on the worktops (many transparent and specular objects, like HISS).
slug: kitchen
description: Kitchen with counters, wall cabinets, a shelf and a small table.
room:
  size: [[3.2, 4.5], [3.0, 4.0], [2.5, 2.8]]
  floor:
    presets: [floor]
    textures: {tiles: 3, checker: 1, wood: 1}
    colors: [[0.55, 0.53, 0.5], [0.35, 0.33, 0.3], [0.7, 0.68, 0.62], [0.25, 0.25, 0.27]]
    scale: [0.3, 0.8]
  walls:
    presets: [painted_wall]
    textures: {plain: 3, tiles: 1}
    colors: [[0.82, 0.8, 0.75], [0.7, 0.75, 0.72], [0.85, 0.85, 0.85], [0.75, 0.68, 0.55]]
    scale: [0.15, 0.4]
  windows: {count: [0, 2], width: [0.8, 1.4], height: [0.8, 1.1], sill: [1.0, 1.15]}
furniture:
  - kind: counter
    count: [1, 2]
    size: [[1.4, 2.6], [0.6, 0.65], [0.88, 0.93]]
    finish:
      presets: [diffuse_furniture]
      colors: [[0.85, 0.85, 0.83], [0.3, 0.32, 0.35], [0.55, 0.42, 0.3], [0.6, 0.7, 0.65]]
      textures: [plain]
    top:
      presets: {diffuse_furniture: 2, wood: 1, polished_steel: 0.5}
      textures: {plain: 2, noise: 2, wood: 1}
      scale: [0.2, 0.6]
  - kind: wall_cabinet
    count: [0, 2]
    near: counter
    relation: above
    optional: true
    holds_objects: 0
  - kind: shelf
    count: [0, 1]
    size: [[0.6, 1.0], [0.3, 0.38], [1.3, 1.8]]
    levels: [3, 4]
    optional: true
    holds_objects: 0.6
  - kind: table
    count: [0, 1]
    size: [[0.8, 1.2], [0.6, 0.8], [0.72, 0.76]]
    chairs: [0, 2]
    place: center
    optional: true
    holds_objects: 0.8
lights:
  ceiling: [1, 3]
  ceiling_power: [60, 140]
  temperature: [3000, 5000]
  lamps: [0, 1]
objects:
  count: [10, 18]
  classes: {T: 0.45, S: 0.35, D: 0.2}
  families: {cup: 2, mug: 2, tumbler: 2, wine_glass: 1, bottle: 2, jar: 2, bowl: 2, plate: 1,
             can: 1.5, box_object: 0.5, vase: 0.3,
             pot: 1, knife: 0.7, fork: 0.7, spoon: 0.7, glass_liquid: 1, pet_bottle: 1,
             food_container: 1, foil: 0.5}
  materials:
    T: {clear_glass: 4, thin_glass: 1, tinted_glass: 1, clear_plastic: 1.5, frosted_glass: 0.5}
    S: {polished_steel: 3, brushed_steel: 2, brushed_aluminium: 1.5, chrome: 1, glazed_ceramic: 2,
        copper: 0.5}
    D: {matte_ceramic: 2, plastic_matte: 1, cardboard: 1, wood: 0.5, rubber: 0.3}
