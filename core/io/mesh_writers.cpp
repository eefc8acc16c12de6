// Hex mesh writers: VTK legacy, VTK XML (.vtu), Medit, Gmsh MSH 4.1 and
// Abaqus, all ASCII. Output is deterministic and locale-independent: doubles
// are printed in the shortest form that reads back bit-identical (std::to_chars
// natively; the fewest of 15/16/17 %g digits where to_chars lacks floating
// point, as in Emscripten's libc++ 13 -- both give the same bytes), and a ','
// decimal separator from a foreign C locale is turned back into '.'. Strings
// are built by appending into one reserved buffer (about 1 s per million
// hexes).
#include "core/io/mesh_writers.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace hex::io {
namespace {

/** Appends an unsigned integer in decimal (no printf: this is the hot loop). */
void AppendUint(std::string* out, uint64_t v) {
  char buf[24];
  int n = 0;
  do {
    buf[n++] = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v != 0);
  while (n > 0) out->push_back(buf[--n]);
}

/** Formats `v` with `digits` significant digits into buf, '.' as decimal
 * separator. */
int FormatDouble(double v, int digits, char* buf, std::size_t size) {
  const int n = std::snprintf(buf, size, "%.*g", digits, v);
  for (int i = 0; i < n; ++i) {
    if (buf[i] == ',') buf[i] = '.';
  }
  return n;
}

/** Parses what FormatDouble wrote. Under a ',' C locale this misreads, and the
 * callers then fall back to 17 (9) digits, which is still exact. */
double ParseBack(const char* buf) { return std::strtod(buf, nullptr); }

/** Appends a T (double or float) in the shortest form that reads back exactly as a T:
 * std::to_chars where the standard library has it (libstdc++ 12), else the fewest of
 * min_digits..max_digits %g digits (Emscripten's libc++ 13 has no floating-point
 * to_chars). */
template <class T>
void AppendShortest(std::string* out, T v, int min_digits, int max_digits) {
  char buf[40];
#if defined(__cpp_lib_to_chars) && __cpp_lib_to_chars >= 201611L
  if (std::isfinite(v)) {
    const std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, v);
    out->append(buf, r.ptr);
    return;
  }
#endif
  int n = 0;
  for (int digits = min_digits; digits <= max_digits; ++digits) {
    n = FormatDouble(v, digits, buf, sizeof buf);
    if (digits == max_digits || static_cast<T>(ParseBack(buf)) == v) break;
  }
  out->append(buf, static_cast<std::size_t>(n));
}

void AppendDouble(std::string* out, double v) { AppendShortest(out, v, 15, 17); }

/** As AppendDouble, in at most 20 characters: Abaqus and CalculiX read at most 20 per field
 *  of a *NODE line (CalculiX stops with "*ERROR reading *NODE" on a longer one, such as the
 *  22 of "1.9347646037784005e-06"). Where the shortest exact form is longer, the most
 *  significant digits that fit (at least 14: a relative change of 1e-14 at most). */
void AppendDouble20(std::string* out, double v) {
  constexpr std::size_t kField = 20;
  const std::size_t start = out->size();
  AppendDouble(out, v);
  if (out->size() - start <= kField) return;
  out->resize(start);
  char buf[40];
  int n = 0;
  for (int digits = 16; digits >= 1; --digits) {
    n = FormatDouble(v, digits, buf, sizeof buf);
    if (n <= static_cast<int>(kField)) break;
  }
  out->append(buf, static_cast<std::size_t>(n));
}
void AppendFloat(std::string* out, float v) { AppendShortest(out, v, 6, 9); }

/** True when a per-hex array is present (one entry per hex; empty means
 * absent). */
template <typename T>
bool HasField(const HexMesh& mesh, const std::vector<T>& field) {
  return !field.empty() && field.size() == mesh.HexCount();
}

/** Appends the node coordinates, one node per line: "x y z<suffix>\n". */
void AppendPoints(const HexMesh& mesh, const char* suffix, std::string* out) {
  for (std::size_t i = 0; i < mesh.NodeCount(); ++i) {
    for (int k = 0; k < 3; ++k) {
      if (k > 0) out->push_back(' ');
      AppendDouble(out, mesh.positions[3 * i + k]);
    }
    out->append(suffix);
    out->push_back('\n');
  }
}

/** Appends the 8 node indices of hex h plus `base`, separated by `sep`. */
void AppendHexNodes(const HexMesh& mesh, std::size_t h, uint64_t base,
                    const char* sep, std::string* out) {
  for (int i = 0; i < 8; ++i) {
    if (i > 0) out->append(sep);
    AppendUint(out, uint64_t{mesh.hexes[8 * h + i]} + base);
  }
}

/** Appends one value per line of a uint8 per-hex array. */
void AppendByteColumn(const std::vector<uint8_t>& v, std::string* out) {
  for (uint8_t x : v) {
    AppendUint(out, x);
    out->push_back('\n');
  }
}

/** Appends one value per line of a float per-hex array. */
void AppendFloatColumn(const std::vector<float>& v, std::string* out) {
  for (float x : v) {
    AppendFloat(out, x);
    out->push_back('\n');
  }
}

/** Output size guess: about 60 bytes per node and 80 per hex. */
std::string Reserved(const HexMesh& mesh) {
  std::string s;
  s.reserve(64 * mesh.NodeCount() + 96 * mesh.HexCount() + 1024);
  return s;
}

/** One VTK legacy SCALARS block of a uint8 per-hex array. */
void AppendVtkByteScalars(const char* name, const std::vector<uint8_t>& v,
                          std::string* out) {
  out->append("SCALARS ").append(name).append(" int 1\nLOOKUP_TABLE default\n");
  AppendByteColumn(v, out);
}

/** VTK legacy CELL_DATA section, omitting arrays that are absent. */
void AppendVtkCellData(const HexMesh& mesh, std::string* out) {
  const bool lv = HasField(mesh, mesh.level), og = HasField(mesh, mesh.origin);
  const bool q = HasField(mesh, mesh.quality), tp = HasField(mesh, mesh.templ);
  if (!lv && !og && !q && !tp) return;
  out->append("CELL_DATA ");
  AppendUint(out, mesh.HexCount());
  out->push_back('\n');
  if (lv) AppendVtkByteScalars("level", mesh.level, out);
  if (og) AppendVtkByteScalars("origin", mesh.origin, out);
  if (tp) AppendVtkByteScalars("template", mesh.templ, out);
  if (q) {
    out->append("SCALARS scaled_jacobian float 1\nLOOKUP_TABLE default\n");
    AppendFloatColumn(mesh.quality, out);
  }
}

/** Opening tag of a VTU DataArray. */
void OpenVtuArray(const char* type, const char* name, int components,
                  std::string* out) {
  out->append("        <DataArray type=\"").append(type).append("\"");
  if (name != nullptr) out->append(" Name=\"").append(name).append("\"");
  if (components > 1) {
    out->append(" NumberOfComponents=\"");
    AppendUint(out, static_cast<uint64_t>(components));
    out->append("\"");
  }
  out->append(" format=\"ascii\">\n");
}

/** Closing tag of a VTU DataArray. */
void CloseVtuArray(std::string* out) { out->append("        </DataArray>\n"); }

/** VTU <Cells>: connectivity, offsets, types. */
void AppendVtuCells(const HexMesh& mesh, std::string* out) {
  const std::size_t nh = mesh.HexCount();
  out->append("      <Cells>\n");
  OpenVtuArray("Int64", "connectivity", 1, out);
  for (std::size_t h = 0; h < nh; ++h) {
    AppendHexNodes(mesh, h, 0, " ", out);
    out->push_back('\n');
  }
  CloseVtuArray(out);
  OpenVtuArray("Int64", "offsets", 1, out);
  for (std::size_t h = 0; h < nh; ++h) {
    AppendUint(out, 8 * (h + 1));
    out->push_back('\n');
  }
  CloseVtuArray(out);
  OpenVtuArray("UInt8", "types", 1, out);
  for (std::size_t h = 0; h < nh; ++h) out->append("12\n");
  CloseVtuArray(out);
  out->append("      </Cells>\n");
}

/** VTU <CellData>, omitting arrays that are absent. */
void AppendVtuCellData(const HexMesh& mesh, std::string* out) {
  const bool lv = HasField(mesh, mesh.level), og = HasField(mesh, mesh.origin);
  const bool q = HasField(mesh, mesh.quality), tp = HasField(mesh, mesh.templ);
  if (!lv && !og && !q && !tp) return;
  out->append(lv ? "      <CellData Scalars=\"level\">\n"
                 : "      <CellData>\n");
  if (tp) {
    OpenVtuArray("UInt8", "template", 1, out);
    AppendByteColumn(mesh.templ, out);
    CloseVtuArray(out);
  }
  if (lv) {
    OpenVtuArray("Int32", "level", 1, out);
    AppendByteColumn(mesh.level, out);
    CloseVtuArray(out);
  }
  if (og) {
    OpenVtuArray("UInt8", "origin", 1, out);
    AppendByteColumn(mesh.origin, out);
    CloseVtuArray(out);
  }
  if (q) {
    OpenVtuArray("Float32", "scaled_jacobian", 1, out);
    AppendFloatColumn(mesh.quality, out);
    CloseVtuArray(out);
  }
  out->append("      </CellData>\n");
}

/** Bounding box of the nodes (an empty box when there are none). */
Box3 NodeBox(const HexMesh& mesh) {
  Box3 b;
  for (std::size_t i = 0; i < mesh.NodeCount(); ++i) {
    for (int k = 0; k < 3; ++k) {
      b.min[k] = std::min(b.min[k], mesh.positions[3 * i + k]);
      b.max[k] = std::max(b.max[k], mesh.positions[3 * i + k]);
    }
  }
  if (mesh.NodeCount() == 0) b.min = b.max = {0, 0, 0};
  return b;
}

/** Gmsh $Entities: one volume entity (tag 1) with the node bounding box. */
void AppendGmshEntities(const HexMesh& mesh, std::string* out) {
  const Box3 b = NodeBox(mesh);
  out->append("$Entities\n0 0 0 1\n1");
  for (double v :
       {b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]}) {
    out->push_back(' ');
    AppendDouble(out, v);
  }
  out->append(" 0 0\n$EndEntities\n");
}

/** Gmsh $Nodes: one block on volume 1, tags 1..N then coordinates. */
void AppendGmshNodes(const HexMesh& mesh, std::string* out) {
  const uint64_t n = mesh.NodeCount();
  out->append("$Nodes\n1 ");
  AppendUint(out, n);
  out->append(n > 0 ? " 1 " : " 0 ");
  AppendUint(out, n);
  out->append("\n3 1 0 ");
  AppendUint(out, n);
  out->push_back('\n');
  for (uint64_t i = 1; i <= n; ++i) {
    AppendUint(out, i);
    out->push_back('\n');
  }
  AppendPoints(mesh, "", out);
  out->append("$EndNodes\n");
}

/** Gmsh $Elements: one block of type 5 (8-node hexahedron), tags 1..H. */
void AppendGmshElements(const HexMesh& mesh, std::string* out) {
  const uint64_t nh = mesh.HexCount();
  out->append("$Elements\n1 ");
  AppendUint(out, nh);
  out->append(nh > 0 ? " 1 " : " 0 ");
  AppendUint(out, nh);
  out->append("\n3 1 5 ");
  AppendUint(out, nh);
  out->push_back('\n');
  for (uint64_t h = 0; h < nh; ++h) {
    AppendUint(out, h + 1);
    out->push_back(' ');
    AppendHexNodes(mesh, h, 1, " ", out);
    out->push_back('\n');
  }
  out->append("$EndElements\n");
}

/** Header of a Gmsh $ElementData block for a scalar field named `name`. */
void AppendGmshDataHeader(const HexMesh& mesh, const char* name,
                          std::string* out) {
  out->append("$ElementData\n1\n\"").append(name).append("\"\n1\n0\n3\n0\n1\n");
  AppendUint(out, mesh.HexCount());
  out->push_back('\n');
}

/** A Gmsh $ElementData block of a uint8 per-hex array. */
void AppendGmshByteData(const HexMesh& mesh, const char* name,
                        const std::vector<uint8_t>& v, std::string* out) {
  AppendGmshDataHeader(mesh, name, out);
  for (std::size_t h = 0; h < v.size(); ++h) {
    AppendUint(out, h + 1);
    out->push_back(' ');
    AppendUint(out, v[h]);
    out->push_back('\n');
  }
  out->append("$EndElementData\n");
}

/** The Gmsh $ElementData block of the scaled Jacobian. */
void AppendGmshQualityData(const HexMesh& mesh, std::string* out) {
  AppendGmshDataHeader(mesh, "scaled_jacobian", out);
  for (std::size_t h = 0; h < mesh.quality.size(); ++h) {
    AppendUint(out, h + 1);
    out->push_back(' ');
    AppendFloat(out, mesh.quality[h]);
    out->push_back('\n');
  }
  out->append("$EndElementData\n");
}

/** Appends the ids (1-based) of the hexes on level `lv`, 16 per line, comma
 * separated. */
void AppendAbaqusIdLines(const std::vector<uint8_t>& level, int lv,
                         std::string* out) {
  std::size_t on_line = 0;
  for (std::size_t h = 0; h < level.size(); ++h) {
    if (level[h] != lv) continue;
    if (on_line > 0) out->append(", ");
    AppendUint(out, h + 1);
    if (++on_line == 16) {
      out->push_back('\n');
      on_line = 0;
    }
  }
  if (on_line > 0) out->push_back('\n');
}

/** Abaqus *ELSET blocks LEVEL<n>, one per refinement level present. */
void AppendAbaqusLevelSets(const HexMesh& mesh, std::string* out) {
  if (!HasField(mesh, mesh.level)) return;
  std::array<bool, 256> present{};
  for (uint8_t lv : mesh.level) present[lv] = true;
  for (int lv = 0; lv < 256; ++lv) {
    if (!present[lv]) continue;
    out->append("*ELSET, ELSET=LEVEL");
    AppendUint(out, static_cast<uint64_t>(lv));
    out->push_back('\n');
    AppendAbaqusIdLines(mesh.level, lv, out);
  }
}

}  // namespace

bool FormatFromPath(const std::string& path, MeshFormat* out) {
  const std::size_t dot = path.find_last_of('.');
  const std::size_t slash = path.find_last_of("/\\");
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash))
    return false;
  std::string ext = path.substr(dot + 1);
  for (char& c : ext)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  static const struct {
    const char* ext;
    MeshFormat format;
  } kTable[] = {{"vtk", MeshFormat::kVtk},
                {"vtu", MeshFormat::kVtu},
                {"mesh", MeshFormat::kMedit},
                {"msh", MeshFormat::kGmsh},
                {"inp", MeshFormat::kAbaqus}};
  for (const auto& e : kTable) {
    if (ext == e.ext) {
      if (out != nullptr) *out = e.format;
      return true;
    }
  }
  return false;
}

const char* FormatExtension(MeshFormat f) {
  switch (f) {
    case MeshFormat::kVtk:
      return "vtk";
    case MeshFormat::kVtu:
      return "vtu";
    case MeshFormat::kMedit:
      return "mesh";
    case MeshFormat::kGmsh:
      return "msh";
    case MeshFormat::kAbaqus:
      return "inp";
  }
  return "vtk";
}

std::string WriteVtk(const HexMesh& mesh) {
  std::string out = Reserved(mesh);
  const uint64_t nh = mesh.HexCount();
  out.append("# vtk DataFile Version 3.0\nhexmesh hexahedral mesh\nASCII\n");
  out.append("DATASET UNSTRUCTURED_GRID\nPOINTS ");
  AppendUint(&out, mesh.NodeCount());
  out.append(" double\n");
  AppendPoints(mesh, "", &out);
  out.append("CELLS ");
  AppendUint(&out, nh);
  out.push_back(' ');
  AppendUint(&out, 9 * nh);
  out.push_back('\n');
  for (uint64_t h = 0; h < nh; ++h) {
    out.append("8 ");
    AppendHexNodes(mesh, h, 0, " ", &out);
    out.push_back('\n');
  }
  out.append("CELL_TYPES ");
  AppendUint(&out, nh);
  out.push_back('\n');
  for (uint64_t h = 0; h < nh; ++h) out.append("12\n");
  AppendVtkCellData(mesh, &out);
  return out;
}

std::string WriteVtu(const HexMesh& mesh) {
  std::string out = Reserved(mesh);
  out.append(
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" "
      "version=\"1.0\" "
      "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  "
      "<UnstructuredGrid>\n");
  out.append("    <Piece NumberOfPoints=\"");
  AppendUint(&out, mesh.NodeCount());
  out.append("\" NumberOfCells=\"");
  AppendUint(&out, mesh.HexCount());
  out.append("\">\n      <Points>\n");
  OpenVtuArray("Float64", "Points", 3, &out);
  AppendPoints(mesh, "", &out);
  CloseVtuArray(&out);
  out.append("      </Points>\n");
  AppendVtuCells(mesh, &out);
  AppendVtuCellData(mesh, &out);
  out.append("    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
  return out;
}

std::string WriteMedit(const HexMesh& mesh) {
  std::string out = Reserved(mesh);
  out.append("MeshVersionFormatted 2\nDimension 3\nVertices\n");
  AppendUint(&out, mesh.NodeCount());
  out.push_back('\n');
  AppendPoints(mesh, " 0", &out);
  out.append("Hexahedra\n");
  AppendUint(&out, mesh.HexCount());
  out.push_back('\n');
  const bool lv = HasField(mesh, mesh.level);
  for (std::size_t h = 0; h < mesh.HexCount(); ++h) {
    AppendHexNodes(mesh, h, 1, " ", &out);
    out.push_back(' ');
    AppendUint(&out, lv ? mesh.level[h] : 0);
    out.push_back('\n');
  }
  out.append("End\n");
  return out;
}

std::string WriteGmsh(const HexMesh& mesh) {
  std::string out = Reserved(mesh);
  out.append("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
  AppendGmshEntities(mesh, &out);
  AppendGmshNodes(mesh, &out);
  AppendGmshElements(mesh, &out);
  if (HasField(mesh, mesh.level))
    AppendGmshByteData(mesh, "level", mesh.level, &out);
  if (HasField(mesh, mesh.origin))
    AppendGmshByteData(mesh, "origin", mesh.origin, &out);
  if (HasField(mesh, mesh.templ))
    AppendGmshByteData(mesh, "template", mesh.templ, &out);
  if (HasField(mesh, mesh.quality)) AppendGmshQualityData(mesh, &out);
  return out;
}

std::string WriteAbaqus(const HexMesh& mesh) {
  std::string out = Reserved(mesh);
  out.append("*HEADING\nhexmesh hexahedral mesh\n*NODE\n");
  for (std::size_t i = 0; i < mesh.NodeCount(); ++i) {
    AppendUint(&out, i + 1);
    for (int k = 0; k < 3; ++k) {
      out.append(", ");
      AppendDouble20(&out, mesh.positions[3 * i + k]);
    }
    out.push_back('\n');
  }
  out.append("*ELEMENT, TYPE=C3D8, ELSET=ALL\n");
  for (std::size_t h = 0; h < mesh.HexCount(); ++h) {
    AppendUint(&out, h + 1);
    out.append(", ");
    AppendHexNodes(mesh, h, 1, ", ", &out);
    out.push_back('\n');
  }
  AppendAbaqusLevelSets(mesh, &out);
  return out;
}

std::string WriteMesh(const HexMesh& mesh, MeshFormat format) {
  switch (format) {
    case MeshFormat::kVtk:
      return WriteVtk(mesh);
    case MeshFormat::kVtu:
      return WriteVtu(mesh);
    case MeshFormat::kMedit:
      return WriteMedit(mesh);
    case MeshFormat::kGmsh:
      return WriteGmsh(mesh);
    case MeshFormat::kAbaqus:
      return WriteAbaqus(mesh);
  }
  return WriteVtk(mesh);
}

}  // namespace hex::io
