# Houses with the structure real homes have (issue 34): the shipped table, plus the furniture that
# things stand on and an `anchors` section that places objects by their furniture, with consistent
# relations (langnav/world/houses/anchors.py says how an entry reads). Select it with
# `--set world.priors=homes` (or this file's path).
extends: priors.yaml

# Layouts (langnav/world/houses/layout.py): corridors of several widths, rooms of several depths,
# open-plan spaces and L-shaped rooms.
layout:
  hall_width: [1.5, 2.6]
  depth: [3.0, 5.4]
  open:
    kitchen|dining room: 0.6
    dining room|living room: 0.4
    kitchen|family room: 0.4
    living room|family room: 0.3
    entryway|living room: 0.3
  nook:                    # an L-shaped room: a room reaching behind a shallower neighbour
    p: 0.8
    width: [0.4, 0.75]

# Added categories (nominal size m, centre height m, placement).
categories:
  counter: [2.4, 0.45, wall]
  coffee maker: [0.3, 1.05, wall]
  coffee table: [1.1, 0.22, any]
  nightstand: [0.5, 0.3, wall]
  pillow: [0.5, 0.6, any]
  lamp: [0.4, 0.85, any]

# Room tables that gain the new furniture (each replaces the shipped table of its room).
objects:
  kitchen:      {counter: [1.0, 1], refrigerator: [0.95, 1], oven: [0.9, 1], microwave: [0.8, 1], sink: [0.95, 1], coffee maker: [0.6, 1], toaster: [0.5, 1], blender: [0.4, 1], cup: [0.8, 3], bowl: [0.7, 3], plate: [0.7, 3], bottle: [0.6, 3], knife: [0.5, 2], fork: [0.4, 2], spoon: [0.4, 2], banana: [0.4, 2], apple: [0.4, 3], orange: [0.3, 2], cabinet: [0.9, 2], stool: [0.5, 3], clock: [0.3, 1], wine glass: [0.3, 2], potted plant: [0.3, 1], sandwich: [0.15, 1], pizza: [0.1, 1], cake: [0.1, 1], hot dog: [0.05, 1]}
  living room:  {couch: [0.9, 1], sofa: [0.5, 1], coffee table: [0.8, 1], tv: [0.85, 1], remote: [0.6, 2], chair: [0.6, 2], lamp: [0.5, 1], potted plant: [0.6, 2], book: [0.5, 3], vase: [0.4, 2], clock: [0.4, 1], fireplace: [0.35, 1], shelf: [0.5, 2], cup: [0.3, 2], laptop: [0.2, 1], teddy bear: [0.1, 1]}
  family room:  {couch: [0.8, 1], coffee table: [0.6, 1], tv: [0.8, 1], remote: [0.5, 2], chair: [0.5, 3], lamp: [0.4, 1], book: [0.5, 4], shelf: [0.5, 2], potted plant: [0.4, 2], teddy bear: [0.3, 2], laptop: [0.2, 1], clock: [0.3, 1], fireplace: [0.2, 1]}
  bedroom:      {bed: [0.98, 1], nightstand: [0.8, 1], pillow: [0.9, 2], lamp: [0.6, 1], chair: [0.4, 1], desk: [0.3, 1], laptop: [0.3, 1], book: [0.5, 3], clock: [0.5, 1], mirror: [0.5, 1], teddy bear: [0.3, 2], cabinet: [0.6, 2], potted plant: [0.3, 1], tv: [0.3, 1], cell phone: [0.3, 1], backpack: [0.3, 1], suitcase: [0.2, 1], hat: [0.2, 1], shoe: [0.3, 2]}

anchors:
  jitter: 0.05
  mirror: 0.1
  place:
    # Kitchen: one counter run carries the sink, the coffee maker and the small appliances; the
    # refrigerator and the oven close its ends; the mug stands beside the coffee maker, the fruit in
    # the bowl, the stools before the counter.
    sink:          [{parent: counter, relation: "on", offset: [0, 0], p: 0.9}]
    coffee maker:  [{parent: counter, relation: "on", offset: [-0.75, 0.05], p: 0.95}]
    toaster:       [{parent: counter, relation: "on", offset: [0.7, 0.05], p: 0.9}]
    blender:       [{parent: counter, relation: "on", offset: [1.0, 0.0], p: 0.8}]
    microwave:     [{parent: counter, relation: above, offset: [-1.0, -0.05, 0.3], p: 0.7}]
    refrigerator:  [{parent: counter, relation: beside, offset: [1.75, 0.1], p: 0.85}]
    oven:          [{parent: counter, relation: beside, offset: [-1.65, 0.05], p: 0.8}]
    stool:         [{parent: counter, relation: in front of, offset: [0, 0.75], spread: [0.9, 0], turn: 180, p: 0.9}]
    cup:
      - {parent: coffee maker, relation: beside, offset: [0.3, 0.05], p: 0.5}
      - {parent: coffee table, relation: "on", offset: [0.25, 0.05], p: 0.3}
      - {parent: desk, relation: "on", offset: [-0.45, 0.05], p: 0.3}
      - {parent: plate, relation: beside, offset: [0.3, 0.15], p: 0.6}
      - {parent: sink, relation: beside, offset: [0.6, 0], p: 0.5}
    bowl:          [{parent: sink, relation: beside, offset: [-0.45, 0.0], p: 0.6}, {parent: dining table, relation: "on", offset: [0, 0], p: 0.3}]
    plate:
      - {parent: sink, relation: beside, offset: [0.45, 0.0], p: 0.5}
      - {parent: chair, relation: in front of, offset: [0, 0.45], turn: 180, p: 0.6}
      - {parent: counter, relation: "on", offset: [0.45, 0.05], p: 0.5}
    banana:        [{parent: bowl, relation: in, offset: [0, 0], p: 0.6}]
    apple:         [{parent: bowl, relation: in, offset: [0, 0], p: 0.6}]
    orange:        [{parent: bowl, relation: in, offset: [0, 0], p: 0.6}]
    bottle:        [{parent: sink, relation: beside, offset: [-0.3, -0.1], p: 0.5}, {parent: counter, relation: "on", offset: [1.05, -0.1], p: 0.3}]
    knife:         [{parent: plate, relation: beside, offset: [0.2, 0], p: 0.7}]
    fork:          [{parent: plate, relation: beside, offset: [-0.2, 0], p: 0.7}]
    spoon:         [{parent: plate, relation: beside, offset: [0.28, 0], p: 0.6}]
    wine glass:    [{parent: plate, relation: beside, offset: [0.2, -0.2], p: 0.7}]
    # Dining room: chairs around the table, a place set before each chair, the vase in the middle.
    chair:
      - {parent: dining table, relation: around, offset: [0, 0.95], p: 0.95}
      - {parent: desk, relation: in front of, offset: [0, 0.6], turn: 180, p: 0.95}
      - {parent: couch, relation: beside, offset: [1.55, 0.35], turn: -30, p: 0.6}
      - {parent: bed, relation: beside, offset: [-1.5, 0.6], p: 0.5}
      - {parent: bench, relation: beside, offset: [1.1, 0.2], p: 0.6}
    vase:          [{parent: dining table, relation: "on", offset: [0, 0], p: 0.5}, {parent: shelf, relation: "on", offset: [0.5, 0], p: 0.3}]
    cake:          [{parent: dining table, relation: "on", offset: [0.3, 0], p: 0.6}]
    pizza:         [{parent: dining table, relation: "on", offset: [-0.3, 0], p: 0.6}]
    # Living and family rooms: the coffee table before the couch, the TV across from it, the remote
    # on the coffee table, the lamp and the plant at the couch's ends.
    coffee table:  [{parent: couch, relation: in front of, offset: [0, 1.0], p: 0.95}, {parent: sofa, relation: in front of, offset: [0, 1.0], p: 0.05}]
    tv:            [{parent: couch, relation: facing, offset: [0, 3.0], p: 0.9}]
    sofa:          [{parent: couch, relation: beside, offset: [-1.9, 0.6], turn: 45, p: 0.6}]
    remote:        [{parent: coffee table, relation: "on", offset: [-0.2, 0.05], p: 0.8}]
    lamp:
      - {parent: nightstand, relation: "on", offset: [0, 0], p: 0.9}
      - {parent: couch, relation: beside, offset: [1.3, 0], p: 0.85}
    potted plant:
      - {parent: couch, relation: beside, offset: [-1.35, -0.05], p: 0.6}
      - {parent: bench, relation: beside, offset: [0.95, 0], p: 0.5}
      - {parent: tv, relation: beside, offset: [-1.0, 0], p: 0.4}
      - {parent: shelf, relation: beside, offset: [0.95, 0], p: 0.5}
      - {parent: desk, relation: beside, offset: [0.95, 0], p: 0.5}
      - {parent: cabinet, relation: "on", offset: [0.35, 0], p: 0.4}
    laptop:        [{parent: desk, relation: "on", offset: [0, -0.05], p: 0.85}, {parent: coffee table, relation: "on", offset: [0.3, 0], p: 0.3}]
    book:
      - {parent: shelf, relation: "on", offset: [0, 0], spread: [0.2, 0], p: 0.8}
      - {parent: nightstand, relation: "on", offset: [0.1, 0], p: 0.4}
      - {parent: desk, relation: "on", offset: [0.4, 0], p: 0.4}
      - {parent: coffee table, relation: "on", offset: [-0.3, 0], p: 0.4}
    fireplace:     [{parent: tv, relation: beside, offset: [-1.6, 0], p: 0.6}]
    clock:
      - {parent: fireplace, relation: above, offset: [0, 0.05], p: 0.6}
      - {parent: couch, relation: above, offset: [0.5, -0.2], p: 0.4}
      - {parent: counter, relation: above, offset: [0.9, -0.2], p: 0.4}
      - {parent: bed, relation: above, offset: [0, -0.9], p: 0.3}
      - {parent: cabinet, relation: above, offset: [0.3, 0], p: 0.5}
      - {parent: shelf, relation: above, offset: [0, 0], p: 0.5}
      - {parent: bench, relation: above, offset: [0.4, -0.1], p: 0.5}
    shelf:
      - {parent: desk, relation: beside, offset: [-1.5, -0.1], p: 0.7}
      - {parent: tv, relation: beside, offset: [1.4, 0], p: 0.5}
      - {parent: bed, relation: beside, offset: [-1.6, -0.6], p: 0.4}
      - {parent: bench, relation: beside, offset: [-1.6, 0], p: 0.4}
    cabinet:
      - {parent: sink, relation: below, offset: [0, 0.05], p: 0.6}
      - {parent: oven, relation: beside, offset: [-1.1, 0], p: 0.6}
      - {parent: bed, relation: facing, offset: [0, 2.3], p: 0.5}
      - {parent: desk, relation: beside, offset: [1.1, 0], p: 0.5}
      - {parent: shelf, relation: beside, offset: [1.4, 0], p: 0.5}
    # Bedroom: the nightstand by the bed's head, the pillows on it against the headboard.
    nightstand:    [{parent: bed, relation: beside, offset: [1.25, -0.7], p: 0.95}]
    pillow:        [{parent: bed, relation: "on", offset: [0, -0.75], p: 0.95}]
    teddy bear:    [{parent: bed, relation: "on", offset: [0.45, -0.4], p: 0.6}]
    cell phone:    [{parent: nightstand, relation: "on", offset: [0.15, 0.05], p: 0.5}, {parent: desk, relation: "on", offset: [0.45, 0.05], p: 0.5}]
    # Office: the laptop on the desk, the keyboard and mouse before it.
    keyboard:      [{parent: laptop, relation: in front of, offset: [0, 0.2], p: 0.8}]
    mouse:         [{parent: laptop, relation: beside, offset: [0.35, 0.1], p: 0.85}]
    scissors:      [{parent: desk, relation: "on", offset: [-0.4, 0], p: 0.5}]
    # Bathrooms: the mirror above the sink, the toothbrush on the sink below it, the toilet beside it.
    mirror:
      - {parent: sink, relation: above, offset: [0, 0.05], p: 0.9}
      - {parent: bench, relation: above, offset: [0, -0.1], p: 0.6}
      - {parent: cabinet, relation: above, offset: [0, 0.05], p: 0.5}
    toothbrush:    [{parent: sink, relation: "on", offset: [0.28, 0], p: 0.9}]
    toilet:        [{parent: sink, relation: beside, offset: [1.0, 0.1], p: 0.8}]
    bathtub:       [{parent: toilet, relation: beside, offset: [1.3, 0], p: 0.6}]
    shower:        [{parent: sink, relation: beside, offset: [-1.3, 0], p: 0.6}]
    # Entryway: shoes before the bench, bags on it, the umbrella beside it.
    shoe:
      - {parent: bench, relation: in front of, offset: [0, 0.35], spread: [0.2, 0], p: 0.7}
      - {parent: shelf, relation: below, offset: [0, 0.1], p: 0.6}
      - {parent: bed, relation: in front of, offset: [0.6, 1.2], p: 0.5}
    handbag:       [{parent: bench, relation: "on", offset: [-0.4, 0], p: 0.6}]
    backpack:      [{parent: bench, relation: "on", offset: [0.4, 0], p: 0.5}, {parent: desk, relation: beside, offset: [-0.9, 0.2], p: 0.5}]
    umbrella:      [{parent: bench, relation: beside, offset: [-1.0, 0], p: 0.7}]
    hat:           [{parent: bench, relation: above, offset: [0, -0.1], p: 0.5}, {parent: shelf, relation: "on", offset: [0.4, 0], p: 0.5}]
    suitcase:      [{parent: shelf, relation: below, offset: [-0.4, 0.1], p: 0.5}]
    tie:           [{parent: shelf, relation: beside, offset: [1.0, 0], p: 0.5}]

# House styles (langnav/world/houses/styles.py): every house draws a light level, a wall palette
# and one finish per floor material, and each room its materials and wall colour.
styles:
  lighting: [0.55, 1.45]
  deviation: 0.05
  floors:
    kitchen:      {tile: 0.6, stone: 0.2, wood: 0.2}
    bathroom:     {tile: 0.85, stone: 0.15}
    toilet:       {tile: 0.85, stone: 0.15}
    laundry room: {tile: 0.6, concrete: 0.4}
    garage:       {concrete: 1.0}
    porch:        {wood: 0.5, stone: 0.3, concrete: 0.2}
    bedroom:      {carpet: 0.55, wood: 0.45}
    closet:       {carpet: 0.6, wood: 0.4}
    "*":          {wood: 0.6, carpet: 0.2, tile: 0.1, stone: 0.1}
  walls:
    bathroom:     {tile: 0.7, paint: 0.3}
    toilet:       {tile: 0.6, paint: 0.4}
    kitchen:      {paint: 0.6, tile: 0.4}
    garage:       {concrete: 0.7, paint: 0.3}
    library:      {panel: 0.5, paint: 0.3, wallpaper: 0.2}
    "*":          {paint: 0.65, wallpaper: 0.25, panel: 0.1}
  palettes:
    warm:    [[232, 212, 182], [205, 160, 120], [242, 232, 212]]
    cool:    [[190, 210, 230], [150, 172, 200], [228, 234, 242]]
    earth:   [[170, 150, 110], [140, 120, 90], [205, 190, 160]]
    white:   [[245, 245, 240], [235, 235, 230], [250, 248, 244]]
    sage:    [[176, 196, 170], [150, 170, 140], [214, 222, 204]]
    blush:   [[236, 200, 196], [214, 170, 168], [246, 226, 220]]
    grey:    [[170, 172, 176], [138, 140, 146], [206, 208, 210]]
    bold:    [[60, 90, 140], [170, 60, 50], [230, 190, 70]]
  finishes:
    wood:     [[150, 100, 60], [196, 150, 100], [110, 70, 40], [220, 190, 140]]
    tile:     [[230, 230, 225], [180, 180, 175], [90, 90, 95], [200, 170, 140]]
    stone:    [[160, 150, 140], [110, 105, 100], [200, 195, 185]]
    carpet:   [[170, 160, 150], [120, 110, 130], [200, 190, 170], [90, 100, 120]]
    concrete: [[150, 150, 150], [120, 120, 118]]
  objects: {dim: 24, variation: 1.0}
  min_angle_deg: 2.5             # a 12 cm mug is seen from 2.7 m, a 2 m couch from 45 m
  # occlusion: 0.8               # an object 80 % behind a nearer one is hidden: off, it leaves 12-24 directional pairs (needs 20)
