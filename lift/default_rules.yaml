# geolift's default lifting rules (print them with `geolift lift --print-default-rules`, edit, and
# pass the file with `geolift lift --rules FILE`). Every key is checked: unknown keys are errors.
#
# A feature is lifted by the first rule whose `match` fits: `labels`, `layers` (any of each) and
# `attributes` (each named attribute one of the listed values; compared as text, case-insensitive).
# A rule with `lift: skip` leaves the features it matches out.
#
# Heights come from lists of sources; the first source that gives a value wins:
#   height_field: {}               the height from `ingest gis --height-field` (buildings: above the base)
#   attribute: NAME, unit: m       a numeric attribute (m, dm, cm, mm, ft) (buildings: above the base)
#   levels: NAME                   a levels attribute times level_height_m (3 m)
#   points: {...}                  a percentile of the point heights inside the polygon grown by
#                                  buffer_m, from `cloud`: classified (lidar, filtered by `classes`),
#                                  unclassified (SfM) or any; fewer than min_points give no value
#   default_m: X                   a fixed value (buildings: height above the base; ground: absolute)
#   terrain: {}                    (a building's base only) the ground surfaces around the footprint:
#                                  each floor vertex at the lowest ground surface meeting it
#
# Ground surfaces are `flat`, `tilted` (a robust plane: ramps), `vertices` (each vertex at the median
# of the points within vertex_radius_m) or `tin` (vertices, plus interior points where the surface
# departs from the points by more than tin_tolerance_m). Ground-level surfaces and building bases are
# stitched to their neighbours where heights differ by less than stitch_threshold_m and closed with
# vertical walls where they differ more.

stitch_threshold_m: 0.5   # metres
terrain_default_m: 0.0    # the ground height where no points say otherwise
point_sources: all        # or a list of reconstruction names

# Overlapping features (a lawn or landuse under building footprints, paths across lawns) become one
# planar partition before lifting, so that each place is lifted once: the place goes to the label
# listed first (labels not listed come after these), then to the layer ingested first, then to the
# lower feature id. Slivers and gaps narrower than tolerance_m are closed. Features with
# `stitch: false` (bridges) are left as they are. The database keeps every feature's own geometry.
overlaps:
  resolve: true
  priority: [building, water, pavement, plants, unknown]
  tolerance_m: 0.05

rules:
  # Bridges and other parts above the ground (Dutch BGT: relatievehoogteligging 1..3): their own
  # surface, not stitched into the ground.
  - name: elevated
    match: {attributes: {relatievehoogteligging: ["1", "2", "3"]}}
    lift: ground
    stitch: false
    surface: flat
    height:
      - points: {cloud: classified, classes: [26, 1], percentile: 50, min_points: 5}
      - points: {cloud: unclassified, percentile: 50, min_points: 5}
      - default_m: 1.0

  # Stairs: steps of rise_m between the low and the high side.
  - name: stairs
    match: {attributes: {function: ["voetpad op trap", "trap", "stairs", "steps"]}}
    lift: stairs
    rise_m: 0.17
    height:
      - points: {cloud: classified, classes: [2, 26], percentile: 50, min_points: 5}
      - points: {cloud: unclassified, percentile: 50, min_points: 5}
      - default_m: 0.0

  # Buildings: LoD1 prisms. Aerial lidar sees roofs: the median of the building points inside the
  # footprint (the LoD1 height with the smallest mean vertical error against them). Ground-level SfM
  # sees facades: its points lie on the footprint's edges, so grow it by a metre and take the top.
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof:
      - height_field: {}
      - levels: levels
        level_height_m: 3.0
      - points: {cloud: classified, classes: [6], percentile: 50, min_points: 10}
      - points: {cloud: unclassified, percentile: 95, buffer_m: 1.0, min_points: 20}
      - default_m: 10.0
    base:
      - terrain: {}
      - points: {cloud: classified, classes: [2, 9], percentile: 10, buffer_m: 3.0, min_points: 5}
      - points: {cloud: unclassified, percentile: 2, buffer_m: 1.0, min_points: 20}
    min_building_height_m: 1.0

  # Water: the measured surface (water returns, and the banks that map polygons of water often
  # include) as a TIN; flat at the median of what the points say where they say little.
  - name: water
    match: {labels: [water]}
    lift: ground
    surface: tin
    vertex_radius_m: 1.0
    tin_tolerance_m: 0.1
    height:
      - points: {cloud: classified, classes: [9, 2], percentile: 50, min_points: 5}
      - points: {cloud: unclassified, percentile: 10, min_points: 5}

  # Roads, paths, squares, yards: each vertex at the ground around it, and interior points where
  # the surface would otherwise depart from the ground by more than 10 cm (kerbs, crowns, slopes).
  - name: pavement
    match: {labels: [pavement]}
    lift: ground
    surface: tin
    vertex_radius_m: 1.0
    tin_tolerance_m: 0.1
    height:
      - points: {cloud: classified, classes: [2], percentile: 50, min_points: 3}
      - points: {cloud: unclassified, percentile: 50, min_points: 5}

  # Everything else on the ground follows the terrain.
  - name: terrain
    match: {labels: [plants, unknown]}
    lift: ground
    surface: tin
    vertex_radius_m: 1.0
    tin_tolerance_m: 0.1
    height:
      - points: {cloud: classified, classes: [2, 9], percentile: 50, min_points: 3}
      - points: {cloud: unclassified, percentile: 50, min_points: 5}

  # Labels added by a label map are lifted like terrain unless a rule above says otherwise.
  - name: other
    match: {}
    lift: ground
    surface: tin
    height:
      - points: {cloud: classified, classes: [2, 9], percentile: 50, min_points: 3}
      - points: {cloud: unclassified, percentile: 50, min_points: 5}
