// Hex mesh writers. Each returns the whole file as a string (the browser downloads bytes;
// the CLI writes them). Per-cell data written where the format allows: `level`, `origin`
// and `scaled_jacobian` (HexMesh::quality).
#pragma once

#include <string>

#include "core/types.h"

namespace hex::io {

enum class MeshFormat { kVtk, kVtu, kMedit, kGmsh, kAbaqus };

/// Format from a file name's extension (.vtk .vtu .mesh .msh .inp, case-insensitive).
/// False when the extension is none of these.
bool FormatFromPath(const std::string& path, MeshFormat* out);
/// "vtk", "vtu", "mesh", "msh", "inp".
const char* FormatExtension(MeshFormat f);

/// VTK legacy ASCII unstructured grid, cell type 12, CELL_DATA level/origin/scaled_jacobian.
std::string WriteVtk(const HexMesh& mesh);
/// VTK XML UnstructuredGrid (.vtu), ASCII data arrays, same cell data.
std::string WriteVtu(const HexMesh& mesh);
/// Medit .mesh (MeshVersionFormatted 2, Dimension 3, Vertices, Hexahedra, 1-based);
/// the hex reference number is the refinement level.
std::string WriteMedit(const HexMesh& mesh);
/// Gmsh MSH 4.1 ASCII, one volume entity, element type 5; $ElementData for the fields.
std::string WriteGmsh(const HexMesh& mesh);
/// Abaqus / CalculiX input deck: *NODE, *ELEMENT TYPE=C3D8, ELSET per level.
std::string WriteAbaqus(const HexMesh& mesh);

std::string WriteMesh(const HexMesh& mesh, MeshFormat format);

}  // namespace hex::io
