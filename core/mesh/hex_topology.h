// The one hexahedron ordering table of hexmesh (VTK_HEXAHEDRON = 12). Every stage, metric
// and writer uses these tables.
//
//          7 -------- 6          z
//         /|         /|          |  y
//        4 -------- 5 |          | /
//        | |        | |          |/
//        | 3 -------|-2          +------ x
//        |/         |/
//        0 -------- 1
//
// Node i of an axis-aligned cell [x0,x1]x[y0,y1]x[z0,z1] sits at
// (kHexCorner[i][0] ? x1 : x0, kHexCorner[i][1] ? y1 : y0, kHexCorner[i][2] ? z1 : z0).
// Medit .mesh, Gmsh (type 5) and Abaqus C3D8 use the same order; only the index base differs.
#pragma once

#include <array>
#include <cstdint>

namespace hex::mesh {

inline constexpr int kHexCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                         {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};

/// Faces with outward normals (counter-clockwise seen from outside) for a positive hex.
/// Order: -z, +z, -y, +y, +x, -x (the judge's order).
inline constexpr int kHexFaces[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                        {2, 3, 7, 6}, {1, 2, 6, 5}, {3, 0, 4, 7}};

inline constexpr int kHexEdges[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                                         {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};

/// At each corner, its three neighbours along the local +x, +y, +z directions (right-handed),
/// so the corner Jacobian columns are p[n0]-p[c], p[n1]-p[c], p[n2]-p[c].
inline constexpr int kCornerNeighbors[8][3] = {{1, 3, 4}, {2, 0, 5}, {3, 1, 6}, {0, 2, 7},
                                               {7, 5, 0}, {4, 6, 1}, {5, 7, 2}, {6, 4, 3}};

}  // namespace hex::mesh
