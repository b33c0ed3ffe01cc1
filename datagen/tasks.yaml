# Task registry: the 57 object-centric categories of the SLeRP paper's statistics table
# (supplementary, Tab. "Statistics for object-centric images") plus the evaluation tasks that
# are not in that table (fruit in tray, cup on saucer). 59 tasks in all; 9 flagged eval_task.
#
# Fields of a task:
#   name             the paper's task name, spelled as in the table (typos included, so the counts
#                    can be traced); corrected spellings are listed under `aliases`
#   pick, placement  the pick object and the placement object with slots
#   paper_images     "#(obj centric)" column of the table (null: not in the table)
#   paper_synthetic  "#synthetic" column (null: not in the table)
#   eval_task        one of the paper's 9 evaluation tasks
#   family           renderer family: grid_tray | compartment | flat_seat | narrow_slot | holder
#   params           renderer parameters of the family (see "Task registry" in docs/datagen.md);
#                    [lo, hi] pairs are sampled uniformly per source
#
# Override this file with the environment variable SLOTNET_TASKS=/path/to/tasks.yaml.
version: 1
tasks:
  - {name: battery in batter compartment, aliases: [battery in battery compartment], pick: battery, placement: battery compartment,
     paper_images: 20, paper_synthetic: 50, family: compartment,
     params: {layout: columns, cells: [2, 4], material: plastic, object: battery, object_fill: [0.55, 0.8]}}
  - {name: bead in bead organizer, pick: bead, placement: bead organizer,
     paper_images: 41, paper_synthetic: 4291, family: grid_tray,
     params: {cavity: square, rows: [3, 5], cols: [4, 7], material: clear_plastic, object: bead, object_fill: [0.45, 0.7]}}
  - {name: block in a toy vehicle, aliases: [block in toy vehicle], pick: block, placement: toy vehicle,
     paper_images: 12, paper_synthetic: 102, family: compartment,
     params: {layout: grid, cells: [2, 4], material: toy_plastic, object: block, decor: wheels, object_fill: [0.55, 0.8]}}
  - {name: book in book holder, pick: book, placement: book holder,
     paper_images: 22, paper_synthetic: 2207, family: narrow_slot,
     params: {kind: book_holder, slots: [3, 6], material: wood, object: book}}
  - {name: bottle in box, pick: bottle, placement: box,
     paper_images: 28, paper_synthetic: 2927, family: grid_tray,
     params: {cavity: square, rows: [2, 3], cols: [2, 4], material: cardboard, object: bottle, object_fill: [0.7, 0.85]}}
  - {name: bottle in organizer, pick: bottle, placement: organizer,
     paper_images: 87, paper_synthetic: 7810, eval_task: true, family: grid_tray,
     params: {cavity: square, rows: [2, 3], cols: [2, 4], material: plastic, object: bottle, object_fill: [0.7, 0.85]}}
  - {name: bread in toaster, pick: bread, placement: toaster,
     paper_images: 84, paper_synthetic: 3896, eval_task: true, family: narrow_slot,
     params: {kind: toaster, slots: [2, 4], material: metal, object: bread}}
  - {name: can in box, pick: can, placement: box,
     paper_images: 5, paper_synthetic: 50, family: grid_tray,
     params: {cavity: square, rows: [2, 3], cols: [2, 4], material: cardboard, object: can, object_fill: [0.75, 0.88]}}
  - {name: can on board, pick: can, placement: board,
     paper_images: 15, paper_synthetic: 557, family: flat_seat,
     params: {seat: board, seats: [2, 4], material: wood, object: can}}
  - {name: candle in organizer, pick: candle, placement: organizer,
     paper_images: 5, paper_synthetic: 450, family: grid_tray,
     params: {cavity: round, rows: [1, 3], cols: [2, 4], material: wood, object: candle, object_fill: [0.7, 0.85]}}
  - {name: capsule in tray, pick: capsule, placement: tray,
     paper_images: 20, paper_synthetic: 1966, family: grid_tray,
     params: {cavity: round, rows: [2, 4], cols: [3, 6], material: clear_plastic, object: capsule, object_fill: [0.6, 0.8]}}
  - {name: cards in organizer, pick: cards, placement: organizer,
     paper_images: 5, paper_synthetic: 51, family: compartment,
     params: {layout: grid, cells: [2, 4], material: plastic, object: cards, object_fill: [0.7, 0.85]}}
  - {name: choclate in organier, aliases: [chocolate in organizer], pick: chocolate, placement: organizer,
     paper_images: 22, paper_synthetic: 200, family: grid_tray,
     params: {cavity: square, rows: [2, 4], cols: [3, 5], material: gold_plastic, object: chocolate, object_fill: [0.6, 0.8]}}
  - {name: coin in organizer, pick: coin, placement: organizer,
     paper_images: 6, paper_synthetic: 451, family: grid_tray,
     params: {cavity: round, rows: [1, 3], cols: [3, 5], material: plastic, object: coin, object_fill: [0.7, 0.88]}}
  - {name: cup in cardboard tray, pick: cup, placement: cardboard tray,
     paper_images: 101, paper_synthetic: 10541, family: grid_tray,
     params: {cavity: round, rows: [1, 2], cols: [2, 2], material: cardboard, object: cup, object_fill: [0.8, 0.92]}}
  - {name: cup on board, pick: cup, placement: board,
     paper_images: 5, paper_synthetic: 245, family: flat_seat,
     params: {seat: board, seats: [2, 4], material: wood, object: cup}}
  - {name: cup on coaster, pick: cup, placement: coaster,
     paper_images: 5, paper_synthetic: 199, family: flat_seat,
     params: {seat: coaster, seats: [2, 4], material: cork, object: cup}}
  - {name: cylinder in organizer, pick: cylinder, placement: organizer,
     paper_images: 49, paper_synthetic: 1705, family: grid_tray,
     params: {cavity: round, rows: [2, 3], cols: [2, 4], material: wood, object: cylinder, object_fill: [0.7, 0.88]}}
  - {name: egg in egg carton, pick: egg, placement: egg carton,
     paper_images: 205, paper_synthetic: 36758, family: grid_tray,
     params: {cavity: round, rows: [2, 3], cols: [3, 6], material: cardboard, object: egg, object_fill: [0.7, 0.85], lid: 0.6}}
  - {name: egg in egg steamer, pick: egg, placement: egg steamer,
     paper_images: 13, paper_synthetic: 649, eval_task: true, family: grid_tray,
     params: {cavity: round, rows: [1, 2], cols: [3, 4], material: metal, object: egg, object_fill: [0.7, 0.85]}}
  - {name: egg in tray, pick: egg, placement: tray,
     paper_images: 22, paper_synthetic: 2116, family: grid_tray,
     params: {cavity: round, rows: [3, 5], cols: [3, 6], material: plastic, object: egg, object_fill: [0.7, 0.85]}}
  - {name: flower in organier, aliases: [flower in organizer], pick: flower, placement: organizer,
     paper_images: 15, paper_synthetic: 250, family: holder,
     params: {kind: vase, openings: [2, 3], material: ceramic, object: flower}}
  - {name: food in organizor, aliases: [food in organizer], pick: food, placement: organizer,
     paper_images: 123, paper_synthetic: 9117, family: compartment,
     params: {layout: bento, cells: [3, 5], material: plastic, object: food, object_fill: [0.55, 0.75]}}
  - {name: food in tray, pick: food, placement: tray,
     paper_images: 10, paper_synthetic: 1250, family: compartment,
     params: {layout: bento, cells: [3, 5], material: metal, object: food, object_fill: [0.55, 0.75]}}
  - {name: fruit in box, pick: fruit, placement: box,
     paper_images: 5, paper_synthetic: 450, family: grid_tray,
     params: {cavity: square, rows: [2, 3], cols: [2, 4], material: cardboard, object: fruit, object_fill: [0.7, 0.85]}}
  - {name: fruit in food organizer, pick: fruit, placement: food organizer,
     paper_images: 35, paper_synthetic: 3146, family: compartment,
     params: {layout: grid, cells: [2, 4], material: plastic, object: fruit, object_fill: [0.55, 0.75]}}
  - {name: fruit in organizer, pick: fruit, placement: organizer,
     paper_images: 155, paper_synthetic: 11303, eval_task: true, family: compartment,
     params: {layout: grid, cells: [3, 6], material: plastic, object: fruit, object_fill: [0.55, 0.75]}}
  - {name: glass in organizer, pick: glass, placement: organizer,
     paper_images: 5, paper_synthetic: 400, family: grid_tray,
     params: {cavity: square, rows: [1, 2], cols: [2, 3], material: wood, object: glass, object_fill: [0.7, 0.85]}}
  - {name: glass on coaster, pick: glass, placement: coaster,
     paper_images: 7, paper_synthetic: 200, family: flat_seat,
     params: {seat: coaster, seats: [2, 4], material: cork, object: glass}}
  - {name: glove in organizer, pick: glove, placement: organizer,
     paper_images: 12, paper_synthetic: 400, family: compartment,
     params: {layout: columns, cells: [2, 3], material: fabric, object: glove, object_fill: [0.6, 0.8]}}
  - {name: ice cube in ice tray, pick: ice cube, placement: ice tray,
     paper_images: 31, paper_synthetic: 661, family: grid_tray,
     params: {cavity: square, rows: [2, 3], cols: [4, 7], material: silicone, object: ice_cube, object_fill: [0.65, 0.82]}}
  - {name: jewerly in organizer, aliases: [jewelry in organizer], pick: jewelry, placement: organizer,
     paper_images: 18, paper_synthetic: 960, family: grid_tray,
     params: {cavity: square, rows: [2, 4], cols: [3, 5], material: velvet, object: jewelry, object_fill: [0.55, 0.75]}}
  - {name: key in organizer, pick: key, placement: organizer,
     paper_images: 6, paper_synthetic: 900, family: compartment,
     params: {layout: grid, cells: [2, 4], material: wood, object: key, object_fill: [0.6, 0.8]}}
  - {name: lip stick in organizer, aliases: [lipstick in organizer], pick: lipstick, placement: organizer,
     paper_images: 14, paper_synthetic: 256, family: grid_tray,
     params: {cavity: round, rows: [2, 3], cols: [3, 6], material: clear_plastic, object: lipstick, object_fill: [0.6, 0.8]}}
  - {name: muffin in muffin tray, pick: muffin, placement: muffin tray,
     paper_images: 63, paper_synthetic: 4150, eval_task: true, family: grid_tray,
     params: {cavity: round, rows: [2, 3], cols: [3, 4], material: metal, object: muffin, object_fill: [0.78, 0.92]}}
  - {name: mug on board, pick: mug, placement: board,
     paper_images: 10, paper_synthetic: 310, family: flat_seat,
     params: {seat: board, seats: [2, 3], material: wood, object: mug}}
  - {name: mug on coaster, pick: mug, placement: coaster,
     paper_images: 66, paper_synthetic: 2453, eval_task: true, family: flat_seat,
     params: {seat: coaster, seats: [2, 4], material: cork, object: mug}}
  - {name: notepad in box, pick: notepad, placement: box,
     paper_images: 15, paper_synthetic: 901, family: compartment,
     params: {layout: grid, cells: [2, 4], material: cardboard, object: notepad, object_fill: [0.7, 0.85]}}
  - {name: peach in box, pick: peach, placement: box,
     paper_images: 12, paper_synthetic: 903, family: grid_tray,
     params: {cavity: round, rows: [2, 3], cols: [2, 4], material: cardboard, object: peach, object_fill: [0.75, 0.9]}}
  - {name: peg in wood base, pick: peg, placement: wood base,
     paper_images: 8, paper_synthetic: 1413, family: grid_tray,
     params: {cavity: round, rows: [2, 4], cols: [3, 5], material: wood, object: peg, object_fill: [0.75, 0.92]}}
  - {name: pen in basket, pick: pen, placement: basket,
     paper_images: 15, paper_synthetic: 793, family: holder,
     params: {kind: basket, openings: [2, 3], material: wicker, object: pen}}
  - {name: pen in cup, pick: pen, placement: cup,
     paper_images: 20, paper_synthetic: 994, family: holder,
     params: {kind: pen_cup, openings: [1, 3], material: ceramic, object: pen}}
  - {name: pen in organizer, pick: pen, placement: organizer,
     paper_images: 103, paper_synthetic: 8690, family: compartment,
     params: {layout: columns, cells: [3, 5], material: plastic, object: pen, object_fill: [0.5, 0.7]}}
  - {name: pen in pen holder, pick: pen, placement: pen holder,
     paper_images: 76, paper_synthetic: 3305, family: holder,
     params: {kind: pen_cup, openings: [2, 4], material: plastic, object: pen}}
  - {name: pen on book, pick: pen, placement: book,
     paper_images: 30, paper_synthetic: 1335, family: flat_seat,
     params: {seat: book, seats: [2, 3], material: paper, object: pen}}
  - {name: pepper in tray, pick: pepper, placement: tray,
     paper_images: 10, paper_synthetic: 492, family: compartment,
     params: {layout: grid, cells: [2, 4], material: plastic, object: pepper, object_fill: [0.6, 0.8]}}
  - {name: pill in pill organizer, pick: pill, placement: pill organizer,
     paper_images: 15, paper_synthetic: 462, family: grid_tray,
     params: {cavity: square, rows: [1, 2], cols: [4, 7], material: clear_plastic, object: pill, object_fill: [0.4, 0.6], flaps: 0.8}}
  - {name: plant in vase, pick: plant, placement: vase,
     paper_images: 12, paper_synthetic: 387, family: holder,
     params: {kind: vase, openings: [1, 3], material: ceramic, object: plant}}
  - {name: rectangle box in tray, pick: rectangle box, placement: tray,
     paper_images: 35, paper_synthetic: 366, family: compartment,
     params: {layout: grid, cells: [2, 4], material: plastic, object: box, object_fill: [0.65, 0.85]}}
  - {name: tangerine in muffin tray, pick: tangerine, placement: muffin tray,
     paper_images: 24, paper_synthetic: 1700, family: grid_tray,
     params: {cavity: round, rows: [2, 3], cols: [3, 4], material: metal, object: tangerine, object_fill: [0.7, 0.85]}}
  - {name: tool in organizer, pick: tool, placement: organizer,
     paper_images: 61, paper_synthetic: 400, family: compartment,
     params: {layout: columns, cells: [3, 5], material: plastic, object: tool, object_fill: [0.55, 0.75]}}
  - {name: toy car in organizer, pick: toy car, placement: organizer,
     paper_images: 14, paper_synthetic: 603, family: compartment,
     params: {layout: grid, cells: [3, 6], material: clear_plastic, object: toy_car, object_fill: [0.6, 0.8]}}
  - {name: tube in tray, pick: tube, placement: tray,
     paper_images: 15, paper_synthetic: 1400, family: compartment,
     params: {layout: columns, cells: [3, 6], material: plastic, object: tube, object_fill: [0.5, 0.7]}}
  - {name: utensil in bowl, pick: utensil, placement: bowl,
     paper_images: 20, paper_synthetic: 850, family: holder,
     params: {kind: bowl, openings: [1, 2], material: ceramic, object: utensil}}
  - {name: utensil in cup, pick: utensil, placement: cup,
     paper_images: 19, paper_synthetic: 2311, family: holder,
     params: {kind: pen_cup, openings: [1, 3], material: metal, object: utensil}}
  - {name: utensil in utensil organizer, pick: utensil, placement: utensil organizer,
     paper_images: 146, paper_synthetic: 14976, eval_task: true, family: compartment,
     params: {layout: columns, cells: [3, 5], material: wood, object: utensil, object_fill: [0.55, 0.75]}}
  - {name: wood in organizer, pick: wood, placement: organizer,
     paper_images: 9, paper_synthetic: 1100, family: compartment,
     params: {layout: grid, cells: [2, 4], material: plastic, object: wood, object_fill: [0.6, 0.8]}}
  # Evaluation tasks that are not in the statistics table (no paper counts).
  - {name: fruit in tray, pick: fruit, placement: tray,
     paper_images: null, paper_synthetic: null, eval_task: true, family: compartment,
     params: {layout: grid, cells: [2, 4], material: plastic, object: fruit, object_fill: [0.55, 0.75]}}
  - {name: cup on saucer, pick: cup, placement: saucer,
     paper_images: null, paper_synthetic: null, eval_task: true, family: flat_seat,
     params: {seat: saucer, seats: [2, 3], material: ceramic, object: cup}}
