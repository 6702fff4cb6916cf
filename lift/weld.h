// Welding a feature's mesh: vertices closer than a tolerance become one, and the triangles that
// collapse are dropped. Run on every mesh when it is final (lift pass 6), so that no triangle has
// an edge shorter than the tolerance: val3dity snaps vertices within 1 mm of each other and then
// finds such triangles degenerate (a wall a fraction of a millimetre high, a crossing point next to
// a corner). The tolerance is twice that, so that after CityJSON's 1 mm grid no edge is one grid
// step long either.
#pragma once

#include <cstdint>
#include <vector>

#include "lift/model.h"

namespace geolift::lift {

inline constexpr double kWeldToleranceM = 0.002;

struct WeldReport {
  int64_t merged_vertices = 0;    // moved onto another vertex
  int64_t dropped_triangles = 0;  // collapsed to an edge or a point
};

// Every vertex within `tolerance_m` of a vertex kept before it (vertices are taken in (x, y, z)
// order, so that meshes sharing a place weld it alike) is replaced by it in the triangles;
// triangles left with a repeated vertex or without area are dropped (with their kinds). The
// vertex array keeps its size: moved vertices are just no longer used. An edge collapse keeps a
// closed shell closed.
WeldReport WeldMesh(FeatureMesh& mesh, double tolerance_m = kWeldToleranceM);

// The same over all the meshes together, so that meshes sharing an edge (the ground sheet, its
// walls and the buildings' floors) weld it alike and no crack opens between them: a vertex moves
// onto the kept vertex of its place whichever mesh holds that (its coordinates become the kept
// vertex's), and within a mesh the vertices of one place become one.
WeldReport WeldMeshes(std::vector<FeatureMesh>& meshes, double tolerance_m = kWeldToleranceM);

}  // namespace geolift::lift
