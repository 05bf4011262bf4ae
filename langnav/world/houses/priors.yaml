# Common-sense layout priors of the procedural houses. Every number here is read by the generator:
# change this table (or pass another file) and the houses change.

# Room types (Matterport3D region categories): size range of the shorter and longer side (m).
rooms:
  bathroom:     {size: [2.4, 3.6]}
  bedroom:      {size: [3.2, 5.0]}
  closet:       {size: [1.8, 2.6]}
  dining room:  {size: [3.2, 5.0]}
  entryway:     {size: [2.4, 3.6]}
  family room:  {size: [3.6, 5.6]}
  garage:       {size: [4.5, 6.0]}
  hallway:      {size: [2.0, 2.0]}
  kitchen:      {size: [3.0, 4.8]}
  laundry room: {size: [2.2, 3.2]}
  library:      {size: [3.0, 4.6]}
  living room:  {size: [4.0, 6.0]}
  office:       {size: [2.8, 4.0]}
  porch:        {size: [3.0, 4.2]}
  stairs:       {size: [3.0, 3.0]}
  toilet:       {size: [1.8, 2.4]}

# Rooms per floor: `required` always, then each optional type with its probability.
floors:
  ground:
    required: [entryway, kitchen, dining room, living room]
    optional: {toilet: 0.8, family room: 0.5, office: 0.4, laundry room: 0.5, garage: 0.35, porch: 0.3, library: 0.25}
  upper:
    required: [bedroom, bedroom, bathroom]
    optional: {bedroom: 0.7, closet: 0.6, bathroom: 0.5, office: 0.4, library: 0.25, toilet: 0.3, laundry room: 0.2}

# Preference for two room types to sit side by side (higher = more likely adjacent).
adjacency:
  kitchen|dining room: 5.0
  dining room|living room: 3.0
  living room|family room: 2.0
  bedroom|bathroom: 3.0
  bedroom|closet: 4.0
  entryway|living room: 2.0
  kitchen|laundry room: 1.5
  garage|entryway: 1.5
  garage|laundry room: 1.5
  office|library: 1.5
  porch|entryway: 3.0
  toilet|entryway: 1.0
  kitchen|bathroom: -3.0
  kitchen|toilet: -2.0
  garage|bedroom: -3.0

# Probability of a door between two adjacent rooms (besides the door to the hallway).
connect:
  kitchen|dining room: 0.9
  dining room|living room: 0.8
  living room|family room: 0.6
  bedroom|bathroom: 0.6
  bedroom|closet: 1.0
  entryway|living room: 0.7
  porch|entryway: 1.0
  garage|laundry room: 0.5
  garage|entryway: 0.5
  office|library: 0.5

# Rooms that open only onto a neighbour of the given type when one is adjacent (no hallway door).
private:
  closet: bedroom
  porch: entryway

# Objects per room type: category -> [probability, max count]. Several instances per house make
# referring expressions necessary.
objects:
  kitchen:      {refrigerator: [0.95, 1], oven: [0.9, 1], microwave: [0.8, 1], sink: [0.95, 1], toaster: [0.5, 1], blender: [0.4, 1], cup: [0.8, 3], bowl: [0.7, 3], plate: [0.7, 3], bottle: [0.6, 3], knife: [0.5, 2], fork: [0.4, 2], spoon: [0.4, 2], banana: [0.4, 2], apple: [0.4, 3], orange: [0.3, 2], cabinet: [0.9, 2], stool: [0.5, 3], clock: [0.3, 1], wine glass: [0.3, 2], potted plant: [0.3, 1], sandwich: [0.15, 1], pizza: [0.1, 1], cake: [0.1, 1], hot dog: [0.05, 1]}
  dining room:  {dining table: [0.95, 1], chair: [0.95, 6], vase: [0.5, 1], cup: [0.5, 3], plate: [0.6, 4], wine glass: [0.5, 4], bowl: [0.4, 2], fork: [0.4, 3], knife: [0.3, 3], potted plant: [0.4, 2], clock: [0.3, 1], cabinet: [0.4, 1], cake: [0.1, 1], pizza: [0.1, 1]}
  living room:  {couch: [0.9, 2], sofa: [0.5, 1], tv: [0.85, 1], remote: [0.6, 2], chair: [0.6, 2], potted plant: [0.6, 2], book: [0.5, 3], vase: [0.4, 2], clock: [0.4, 1], fireplace: [0.35, 1], shelf: [0.5, 2], cup: [0.3, 2], laptop: [0.2, 1], teddy bear: [0.1, 1]}
  family room:  {couch: [0.8, 2], tv: [0.8, 1], remote: [0.5, 2], chair: [0.5, 3], book: [0.5, 4], shelf: [0.5, 2], potted plant: [0.4, 2], teddy bear: [0.3, 2], laptop: [0.2, 1], clock: [0.3, 1], fireplace: [0.2, 1]}
  bedroom:      {bed: [0.98, 1], chair: [0.4, 1], desk: [0.3, 1], laptop: [0.3, 1], book: [0.5, 3], clock: [0.5, 1], mirror: [0.5, 1], teddy bear: [0.3, 2], cabinet: [0.6, 2], potted plant: [0.3, 1], tv: [0.3, 1], cell phone: [0.3, 1], backpack: [0.3, 1], suitcase: [0.2, 1], hat: [0.2, 1], shoe: [0.3, 2]}
  bathroom:     {toilet: [0.95, 1], sink: [0.95, 1], mirror: [0.9, 1], bathtub: [0.6, 1], shower: [0.6, 1], toothbrush: [0.7, 2], bottle: [0.4, 2], cabinet: [0.5, 1], scissors: [0.2, 1]}
  toilet:       {toilet: [0.98, 1], sink: [0.9, 1], mirror: [0.7, 1], toothbrush: [0.3, 1]}
  closet:       {shelf: [0.8, 2], suitcase: [0.5, 2], shoe: [0.7, 3], hat: [0.5, 2], handbag: [0.5, 2], tie: [0.4, 2], backpack: [0.4, 1], umbrella: [0.3, 1]}
  office:       {desk: [0.95, 1], chair: [0.95, 2], laptop: [0.7, 1], keyboard: [0.7, 1], mouse: [0.7, 1], book: [0.7, 4], shelf: [0.7, 2], cell phone: [0.4, 1], clock: [0.4, 1], potted plant: [0.4, 1], scissors: [0.3, 1], cup: [0.4, 2], tv: [0.2, 1]}
  library:      {shelf: [0.95, 3], book: [0.95, 6], chair: [0.8, 2], couch: [0.4, 1], desk: [0.4, 1], clock: [0.4, 1], vase: [0.3, 1], potted plant: [0.3, 1]}
  entryway:     {bench: [0.6, 1], umbrella: [0.6, 2], shoe: [0.7, 3], hat: [0.4, 2], mirror: [0.5, 1], potted plant: [0.5, 1], clock: [0.3, 1], backpack: [0.3, 1], handbag: [0.3, 1], cabinet: [0.4, 1]}
  hallway:      {potted plant: [0.4, 2], clock: [0.3, 1], mirror: [0.3, 1], bench: [0.2, 1], vase: [0.3, 1], shelf: [0.2, 1]}
  laundry room: {sink: [0.6, 1], cabinet: [0.7, 2], shelf: [0.5, 1], bottle: [0.5, 3], scissors: [0.2, 1]}
  garage:       {shelf: [0.7, 2], cabinet: [0.5, 2], bench: [0.3, 1], backpack: [0.2, 1], umbrella: [0.2, 1], bottle: [0.3, 2]}
  porch:        {bench: [0.7, 1], chair: [0.7, 2], potted plant: [0.8, 3], umbrella: [0.3, 1]}
  stairs:       {potted plant: [0.2, 1], clock: [0.2, 1]}

# Object categories: nominal size (m, largest extent), height of its centre above the floor (m)
# and whether it stands against a wall.
categories:
  bench: [1.4, 0.25, wall]
  hat: [0.3, 1.1, any]
  backpack: [0.5, 0.3, any]
  umbrella: [0.9, 0.5, wall]
  shoe: [0.3, 0.05, any]
  handbag: [0.35, 0.5, any]
  tie: [0.4, 1.2, wall]
  suitcase: [0.7, 0.35, any]
  bottle: [0.3, 0.9, any]
  plate: [0.25, 0.8, any]
  wine glass: [0.2, 0.85, any]
  cup: [0.12, 0.85, any]
  fork: [0.18, 0.8, any]
  knife: [0.22, 0.8, any]
  spoon: [0.16, 0.8, any]
  bowl: [0.2, 0.85, any]
  banana: [0.2, 0.85, any]
  apple: [0.1, 0.85, any]
  sandwich: [0.15, 0.85, any]
  orange: [0.1, 0.85, any]
  hot dog: [0.18, 0.85, any]
  pizza: [0.35, 0.8, any]
  cake: [0.3, 0.9, any]
  chair: [0.9, 0.45, any]
  couch: [2.1, 0.45, wall]
  potted plant: [0.8, 0.4, any]
  bed: [2.0, 0.4, wall]
  mirror: [0.9, 1.5, wall]
  dining table: [1.8, 0.4, center]
  desk: [1.3, 0.4, wall]
  toilet: [0.7, 0.4, wall]
  tv: [1.2, 1.2, wall]
  laptop: [0.35, 0.8, any]
  mouse: [0.1, 0.78, any]
  remote: [0.18, 0.5, any]
  keyboard: [0.45, 0.78, any]
  cell phone: [0.15, 0.8, any]
  microwave: [0.5, 1.1, wall]
  oven: [0.8, 0.45, wall]
  toaster: [0.3, 0.95, wall]
  sink: [0.7, 0.85, wall]
  refrigerator: [1.8, 0.9, wall]
  blender: [0.35, 1.0, wall]
  book: [0.25, 0.8, any]
  clock: [0.35, 1.8, wall]
  vase: [0.4, 0.8, any]
  scissors: [0.18, 0.8, any]
  teddy bear: [0.45, 0.4, any]
  toothbrush: [0.18, 0.9, wall]
  sofa: [2.2, 0.45, wall]
  cabinet: [1.2, 0.7, wall]
  shelf: [1.6, 0.9, wall]
  bathtub: [1.7, 0.3, wall]
  shower: [1.0, 1.0, wall]
  fireplace: [1.5, 0.6, wall]
  stool: [0.5, 0.35, any]

# Colour names and the RGB they are drawn with.
colours:
  red: [200, 40, 40]
  blue: [40, 70, 200]
  green: [40, 150, 60]
  yellow: [225, 200, 40]
  white: [235, 235, 235]
  black: [30, 30, 30]
  brown: [120, 80, 40]
  grey: [130, 130, 130]
  orange: [235, 130, 30]
  pink: [230, 130, 170]

# Instance size classes: name and scale of the category's nominal size.
sizes: {small: 0.75, medium: 1.0, large: 1.3}
