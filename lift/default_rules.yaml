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
#                                  buffer_m; fewer than min_points give no value
#   roof_points: {...}             (roofs) a percentile (50) of the points inside the footprint, where
#                                  they see its roof: at least min_coverage (0.5) of its cell_m (1 m)
#                                  cells hold points spanning at most max_cell_range_m (2 m) in height
#                                  (a roof, where facade points span the wall); min_points 10
#   facade_top: {...}              (roofs) the top of the facade points within edge_m (1 m) of the
#                                  footprint's edges: binned along each edge (bin_m 2 m), each bin of
#                                  min_bin_points (3) its highest point below any stray point above
#                                  the wall, then the percentile (90) of the bins' tops over at least
#                                  min_bins (3) bins and min_points (20) points
#   ground_around: {...}           a percentile of the points outside the polygon within buffer_m (3 m)
#   interpolated: {...}            the ground points in 2 m cells (each its points' median)
#                                  interpolated by inverse squared distance (8 nearest cells within
#                                  max_distance_m, 100 m) at the polygon's vertices: where a polygon
#                                  has no points of its own
#   default_m: X                   a fixed value (buildings: height above the base; ground: absolute)
#   terrain: {}                    (a building's base only) the ground surfaces around the footprint:
#                                  each floor vertex at the lowest ground surface meeting it
# The point sources take points from `cloud`: classified (lidar, and SfM after `geolift classify`,
# filtered by `classes`: ASPRS 2 ground, 6 building, 9 water, ...), unclassified (SfM before it) or
# any (the default). With away_from_buildings_m: D, unclassified points inside a building footprint
# or within D of one are left out: the facade points of ground-level SfM never lift the ground.
#
# Ground surfaces are `flat`, `tilted` (a robust plane: ramps), `vertices` (each vertex at the median
# of the points within vertex_radius_m) or `tin` (vertices, plus interior points where the surface
# departs from the points by more than tin_tolerance_m; each the median of a 2 m cell of at least
# tin_min_points, 3, points). Ground-level surfaces and building bases are
# stitched to their neighbours where heights differ by less than stitch_threshold_m and closed with
# vertical walls where they differ more.

stitch_threshold_m: 0.5   # metres
terrain_default_m: 0.0    # the ground height where no source says otherwise (a project without ground points)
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
      - points: {cloud: unclassified, percentile: 50, min_points: 5, away_from_buildings_m: 1.0}
      - interpolated: {classes: [2, 9], away_from_buildings_m: 1.0}

  # Buildings: LoD1 prisms. Where a cloud sees roofs (aerial lidar, aerial SfM), the median of the
  # building points inside the footprint (the LoD1 height with the smallest mean vertical error
  # against them). Ground-level SfM sees facades: the top of the facade points along the footprint's
  # edges. The base: the ground around the footprint (the ground surfaces meeting it, else the
  # ground points in a ring around it, else the ground interpolated), never the points inside.
  - name: buildings
    match: {labels: [building]}
    lift: building
    roof:
      - height_field: {}
      - levels: levels
        level_height_m: 3.0
      - roof_points: {classes: [6], percentile: 50, min_points: 10}
      - facade_top: {classes: [6], edge_m: 1.0, bin_m: 2.0, percentile: 90, min_points: 20}
      - default_m: 10.0
    base:
      - terrain: {}
      - ground_around: {classes: [2, 9], buffer_m: 3.0, percentile: 10, min_points: 5,
                        away_from_buildings_m: 1.0}
      - interpolated: {classes: [2, 9], away_from_buildings_m: 1.0}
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
      - points: {cloud: unclassified, percentile: 10, min_points: 5, away_from_buildings_m: 1.0}
      - interpolated: {classes: [9, 2], away_from_buildings_m: 1.0}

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
      - points: {cloud: unclassified, percentile: 50, min_points: 5, away_from_buildings_m: 1.0}
      # A raised plaza or terrace: the ground filter calls its points objects (they stand above the
      # terrain around them), but away from buildings they are the pavement's own surface.
      - points: {cloud: classified, classes: [1], percentile: 50, min_points: 5,
                 away_from_buildings_m: 1.0}
      # No points on it: the map's own height for it, where it gives one (metres above the terrain
      # default), then the ground around it.
      - attribute: base_height_m
        unit: m
      - interpolated: {classes: [2, 9], away_from_buildings_m: 1.0}

  # Everything else on the ground follows the terrain: the ground points only (ASPRS 2 and 9, never
  # the facade points of buildings standing on it), and where a polygon has none, the ground
  # around it interpolated.
  - name: terrain
    match: {labels: [plants, unknown]}
    lift: ground
    surface: tin
    vertex_radius_m: 1.0
    tin_tolerance_m: 0.1
    height:
      - points: {cloud: classified, classes: [2, 9], percentile: 50, min_points: 3}
      - points: {cloud: unclassified, percentile: 50, min_points: 5, away_from_buildings_m: 1.0}
      - interpolated: {classes: [2, 9], away_from_buildings_m: 1.0}

  # Labels added by a label map are lifted like terrain unless a rule above says otherwise.
  - name: other
    match: {}
    lift: ground
    surface: tin
    height:
      - points: {cloud: classified, classes: [2, 9], percentile: 50, min_points: 3}
      - points: {cloud: unclassified, percentile: 50, min_points: 5, away_from_buildings_m: 1.0}
      - interpolated: {classes: [2, 9], away_from_buildings_m: 1.0}
