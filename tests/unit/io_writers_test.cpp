// Tests of the hex mesh writers: exact format structure, number round-trip,
// per-cell data, a meshio read-back of all five formats
// (tests/cli/roundtrip_meshio.py) and the judge's verdict on the
// .vtk/.vtu/.mesh output.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "common/required_tool.h"
#include "core/io/mesh_writers.h"
#include "core/mesh/hex_topology.h"

namespace hex::io {
namespace {

namespace fs = std::filesystem;

/** An nx*ny*nz block of hexes, rotated and offset so coordinates have long
 * decimals; per-hex level, origin and (made-up) scaled Jacobian values. */
HexMesh Block(int nx, int ny, int nz, bool with_quality = true) {
  HexMesh m;
  const double c = std::cos(0.4), s = std::sin(0.4);
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) {
        const double x = 0.1 * i, y = 0.1 * j + 0.01 * i, z = 0.3 * k;
        m.positions.insert(m.positions.end(), {c * x - s * y - 1.5,
                                               s * x + c * y + 1e-7, z + 1e3});
      }
  auto node = [&](int i, int j, int k) {
    return static_cast<uint32_t>(i + (nx + 1) * (j + (ny + 1) * k));
  };
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        for (const auto& corner : mesh::kHexCorner) {
          m.hexes.push_back(node(i + corner[0], j + corner[1], k + corner[2]));
        }
        m.level.push_back(static_cast<uint8_t>((i + j + k) % 3));
        m.origin.push_back(static_cast<uint8_t>(i % 3));
      }
  if (with_quality) {  // any per-hex float will do; io does not depend on
                       // quality
    for (std::size_t h = 0; h < m.HexCount(); ++h) {
      m.quality.push_back(1.0f - 0.0123f * static_cast<float>(h));
    }
  }
  return m;
}

std::vector<std::string> Lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

std::size_t IndexOf(const std::vector<std::string>& lines,
                    const std::string& what) {
  for (std::size_t i = 0; i < lines.size(); ++i)
    if (lines[i] == what) return i;
  return lines.size();
}

/** Runs a shell command; returns the exit code, or -1 if it did not exit
 * normally. */
int RunShell(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  if (rc == -1 || !WIFEXITED(rc)) return -1;
  return WEXITSTATUS(rc);
}

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path TempDir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(MeshWriters, FormatFromPathAndExtension) {
  MeshFormat f;
  ASSERT_TRUE(FormatFromPath("out/a.VTK", &f));
  EXPECT_EQ(f, MeshFormat::kVtk);
  ASSERT_TRUE(FormatFromPath("a.b.vtu", &f));
  EXPECT_EQ(f, MeshFormat::kVtu);
  ASSERT_TRUE(FormatFromPath("x.Mesh", &f));
  EXPECT_EQ(f, MeshFormat::kMedit);
  ASSERT_TRUE(FormatFromPath("x.msh", &f));
  EXPECT_EQ(f, MeshFormat::kGmsh);
  ASSERT_TRUE(FormatFromPath("C:\\dir\\x.inp", &f));
  EXPECT_EQ(f, MeshFormat::kAbaqus);
  EXPECT_FALSE(FormatFromPath("x.stl", &f));
  EXPECT_FALSE(FormatFromPath("noext", &f));
  EXPECT_FALSE(FormatFromPath("dir.vtk/file", &f));
  EXPECT_FALSE(FormatFromPath("x.", &f));
  for (MeshFormat g : {MeshFormat::kVtk, MeshFormat::kVtu, MeshFormat::kMedit,
                       MeshFormat::kGmsh, MeshFormat::kAbaqus}) {
    MeshFormat back;
    ASSERT_TRUE(FormatFromPath(std::string("m.") + FormatExtension(g), &back));
    EXPECT_EQ(back, g);
  }
}

TEST(MeshWriters, WriteMeshDispatches) {
  const HexMesh m = Block(2, 1, 1);
  EXPECT_EQ(WriteMesh(m, MeshFormat::kVtk), WriteVtk(m));
  EXPECT_EQ(WriteMesh(m, MeshFormat::kVtu), WriteVtu(m));
  EXPECT_EQ(WriteMesh(m, MeshFormat::kMedit), WriteMedit(m));
  EXPECT_EQ(WriteMesh(m, MeshFormat::kGmsh), WriteGmsh(m));
  EXPECT_EQ(WriteMesh(m, MeshFormat::kAbaqus), WriteAbaqus(m));
}

TEST(MeshWriters, VtkLegacyStructure) {
  const HexMesh m = Block(3, 2, 2);
  const auto l = Lines(WriteVtk(m));
  ASSERT_GE(l.size(), 5u);
  EXPECT_EQ(l[0], "# vtk DataFile Version 3.0");
  EXPECT_EQ(l[2], "ASCII");
  EXPECT_EQ(l[3], "DATASET UNSTRUCTURED_GRID");
  EXPECT_EQ(l[4], "POINTS 36 double");
  const std::size_t cells = IndexOf(l, "CELLS 12 108");
  ASSERT_EQ(cells, 5u + 36u);
  EXPECT_EQ(l[cells + 1].substr(0, 2), "8 ");
  const std::size_t types = IndexOf(l, "CELL_TYPES 12");
  ASSERT_EQ(types, cells + 13);
  EXPECT_EQ(l[types + 1], "12");
  const std::size_t data = IndexOf(l, "CELL_DATA 12");
  ASSERT_EQ(data, types + 13);
  EXPECT_EQ(l[data + 1], "SCALARS level int 1");
  EXPECT_EQ(l[data + 2], "LOOKUP_TABLE default");
  EXPECT_EQ(IndexOf(l, "SCALARS origin int 1"), data + 15);
  EXPECT_EQ(IndexOf(l, "SCALARS scaled_jacobian float 1"), data + 29);
  EXPECT_EQ(l.size(), data + 43);
}

TEST(MeshWriters, CoordinatesRoundTripExactly) {
  HexMesh m = Block(2, 2, 1);
  m.positions[0] = 0.1 + 0.2;  // 0.30000000000000004
  m.positions[1] = 1.0 / 3.0;
  m.positions[2] = -1e-300;
  m.positions[3] = 123456789.123456789;
  const auto l = Lines(WriteVtk(m));
  for (std::size_t i = 0; i < m.NodeCount(); ++i) {
    std::istringstream row(l[5 + i]);
    for (int k = 0; k < 3; ++k) {
      std::string tok;
      ASSERT_TRUE(row >> tok);
      EXPECT_EQ(std::strtod(tok.c_str(), nullptr), m.positions[3 * i + k])
          << tok;
      EXPECT_EQ(tok.find(','), std::string::npos);
    }
  }
  EXPECT_EQ(l[5].substr(0, 19), "0.30000000000000004");
  const std::string medit = WriteMedit(m);
  EXPECT_NE(medit.find(" 1000.3 0\n"),
            std::string::npos);  // shortest form where exact
}

TEST(MeshWriters, EmptyQualityOmitsScaledJacobian) {
  const HexMesh m = Block(2, 1, 1, /*with_quality=*/false);
  for (MeshFormat f : {MeshFormat::kVtk, MeshFormat::kVtu, MeshFormat::kGmsh}) {
    const std::string s = WriteMesh(m, f);
    EXPECT_EQ(s.find("scaled_jacobian"), std::string::npos)
        << FormatExtension(f);
    EXPECT_NE(s.find("level"), std::string::npos) << FormatExtension(f);
  }
}

TEST(MeshWriters, VtuStructure) {
  const std::string s = WriteVtu(Block(3, 2, 2));
  EXPECT_EQ(
      s.rfind("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\"", 0),
      0u);
  EXPECT_NE(s.find("<Piece NumberOfPoints=\"36\" NumberOfCells=\"12\">"),
            std::string::npos);
  EXPECT_NE(s.find("type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" "
                   "format=\"ascii\""),
            std::string::npos);
  for (const char* a :
       {"type=\"Int64\" Name=\"connectivity\"",
        "type=\"Int64\" Name=\"offsets\"", "type=\"UInt8\" Name=\"types\"",
        "type=\"Int32\" Name=\"level\"", "type=\"UInt8\" Name=\"origin\"",
        "type=\"Float32\" Name=\"scaled_jacobian\""})
    EXPECT_NE(s.find(a), std::string::npos) << a;
  EXPECT_NE(s.find("\n96\n        </DataArray>"),
            std::string::npos);  // last offset
  EXPECT_EQ(s.substr(s.size() - 11), "</VTKFile>\n");
}

TEST(MeshWriters, MeditStructure) {
  const HexMesh m = Block(3, 2, 2);
  const auto l = Lines(WriteMedit(m));
  EXPECT_EQ(l[0], "MeshVersionFormatted 2");
  EXPECT_EQ(l[1], "Dimension 3");
  EXPECT_EQ(l[2], "Vertices");
  EXPECT_EQ(l[3], "36");
  EXPECT_EQ(l[4].substr(l[4].size() - 2), " 0");
  ASSERT_EQ(l[40], "Hexahedra");
  EXPECT_EQ(l[41], "12");
  // first hex: 1-based nodes, reference = level
  EXPECT_EQ(l[42], "1 2 6 5 13 14 18 17 0");
  EXPECT_EQ(l[43], "2 3 7 6 14 15 19 18 1");
  EXPECT_EQ(l[54], "End");
}

TEST(MeshWriters, GmshStructure) {
  const auto l = Lines(WriteGmsh(Block(3, 2, 2)));
  EXPECT_EQ(l[0], "$MeshFormat");
  EXPECT_EQ(l[1], "4.1 0 8");
  EXPECT_EQ(l[3], "$Entities");
  EXPECT_EQ(l[4], "0 0 0 1");
  EXPECT_EQ(l[5].substr(0, 2), "1 ");
  EXPECT_EQ(l[5].substr(l[5].size() - 4), " 0 0");
  const std::size_t nodes = IndexOf(l, "$Nodes");
  EXPECT_EQ(l[nodes + 1], "1 36 1 36");
  EXPECT_EQ(l[nodes + 2], "3 1 0 36");
  const std::size_t elems = IndexOf(l, "$Elements");
  EXPECT_EQ(elems, nodes + 3 + 72 + 1);
  EXPECT_EQ(l[elems + 1], "1 12 1 12");
  EXPECT_EQ(l[elems + 2], "3 1 5 12");
  EXPECT_EQ(l[elems + 3], "1 1 2 6 5 13 14 18 17");
  std::size_t blocks = 0;
  for (const auto& line : l) blocks += line == "$ElementData";
  EXPECT_EQ(blocks, 3u);
  const std::size_t level = IndexOf(l, "\"level\"");
  ASSERT_LT(level, l.size());
  EXPECT_EQ(l[level + 5], "1");   // one component
  EXPECT_EQ(l[level + 6], "12");  // entries
  EXPECT_EQ(l[level + 7], "1 0");
}

TEST(MeshWriters, AbaqusStructureAndSixteenIdsPerLine) {
  const HexMesh m = Block(10, 5, 3);  // 150 hexes, 50 on each level
  const auto l = Lines(WriteAbaqus(m));
  EXPECT_EQ(l[0], "*HEADING");
  EXPECT_EQ(l[2], "*NODE");
  EXPECT_EQ(l[3].substr(0, 3), "1, ");
  const std::size_t el = IndexOf(l, "*ELEMENT, TYPE=C3D8, ELSET=ALL");
  ASSERT_EQ(el, 3 + m.NodeCount());
  EXPECT_EQ(l[el + 1], "1, 1, 2, 13, 12, 67, 68, 79, 78");
  std::vector<int> ids_per_level(3, 0);
  int current = -1;
  for (std::size_t i = el + 1 + m.HexCount(); i < l.size(); ++i) {
    if (l[i].rfind("*ELSET, ELSET=LEVEL", 0) == 0) {
      current = std::stoi(l[i].substr(19));
      continue;
    }
    ASSERT_GE(current, 0) << l[i];
    int ids = 1;
    for (char ch : l[i]) ids += ch == ',';
    EXPECT_LE(ids, 16) << l[i];
    ids_per_level[current] += ids;
    std::istringstream row(l[i]);
    for (std::string tok; std::getline(row, tok, ',');) {
      EXPECT_EQ(m.level[std::stoul(tok) - 1], current) << tok;
    }
  }
  EXPECT_EQ(ids_per_level, (std::vector<int>{50, 50, 50}));
}

// CalculiX (and Abaqus) read at most 20 characters per *NODE field: coordinates whose
// shortest exact form is longer (a fitted mesh's, such as 1.9347646037784005e-06) are
// written in 20, and read back within 1e-13 relative.
TEST(MeshWriters, AbaqusNodeFieldsFitTwentyCharacters) {
  HexMesh m = Block(1, 1, 1);
  const double awkward[] = {1.9347646037784005e-06, -1.3830343402621101e-300, 15.372906230827201,
                            -0.12345678901234567, 123456789.12345678, 1e-320};
  for (std::size_t i = 0; i < m.positions.size(); ++i) m.positions[i] = awkward[i % 6] * (1 + 1e-3 * i);
  const auto l = Lines(WriteAbaqus(m));
  ASSERT_GE(l.size(), 3 + m.NodeCount());
  for (std::size_t v = 0; v < m.NodeCount(); ++v) {
    std::istringstream row(l[3 + v]);
    std::string tok;
    std::getline(row, tok, ',');
    EXPECT_EQ(std::stoul(tok), v + 1);
    for (int k = 0; k < 3; ++k) {
      ASSERT_TRUE(std::getline(row, tok, ',')) << l[3 + v];
      const std::string field = tok.substr(tok.find_first_not_of(' '));
      EXPECT_LE(field.size(), 20u) << field;
      const double x = m.positions[3 * v + k], y = std::strtod(field.c_str(), nullptr);
      EXPECT_LE(std::fabs(y - x), 1e-13 * std::fabs(x) + 1e-300) << field << " for " << x;
    }
  }
}

TEST(MeshWriters, EmptyMeshIsWellFormed) {
  const HexMesh m;
  EXPECT_NE(WriteVtk(m).find("POINTS 0 double\nCELLS 0 0\nCELL_TYPES 0\n"),
            std::string::npos);
  EXPECT_NE(WriteMedit(m).find("Hexahedra\n0\nEnd\n"), std::string::npos);
  EXPECT_NE(WriteGmsh(m).find("$Nodes\n1 0 0 0\n3 1 0 0\n$EndNodes"),
            std::string::npos);
  EXPECT_EQ(WriteAbaqus(m).find("*ELSET"), std::string::npos);
}

/** The summary roundtrip_meshio.py checks, computed from the mesh itself. */
std::string ExpectedJson(const HexMesh& m) {
  double sum = 0, abs_sum = 0, sj_sum = 0;
  for (double v : m.positions) sum += v, abs_sum += std::fabs(v);
  uint64_t conn = 0, level = 0, origin = 0;
  for (std::size_t i = 0; i < m.hexes.size(); ++i)
    conn += (i % 8 + 1) * uint64_t{m.hexes[i]};
  for (uint8_t v : m.level) level += v;
  for (uint8_t v : m.origin) origin += v;
  for (float v : m.quality) sj_sum += v;
  char buf[512];
  std::snprintf(
      buf, sizeof buf,
      "{\"nodes\": %zu, \"hexes\": %zu, \"coord_sum\": %.17g, "
      "\"coord_abs_sum\": %.17g, "
      "\"conn_checksum\": %llu, \"level_sum\": %llu",
      m.NodeCount(), m.HexCount(), sum, abs_sum,
      static_cast<unsigned long long>(conn),
      static_cast<unsigned long long>(level));
  std::string json = buf;
  // Only the fields the mesh has: the checker requires every field named here.
  if (!m.origin.empty())
    json += ", \"origin_sum\": " + std::to_string(origin);
  if (!m.quality.empty()) {
    std::snprintf(buf, sizeof buf, ", \"sj_sum\": %.17g", sj_sum);
    json += buf;
  }
  return json + "}\n";
}

void WriteAllFormats(const HexMesh& m, const fs::path& dir) {
  for (MeshFormat f : {MeshFormat::kVtk, MeshFormat::kVtu, MeshFormat::kMedit,
                       MeshFormat::kGmsh, MeshFormat::kAbaqus}) {
    std::ofstream(dir / (std::string("block.") + FormatExtension(f)),
                  std::ios::binary)
        << WriteMesh(m, f);
  }
  std::ofstream(dir / "expected.json") << ExpectedJson(m);
}

TEST(MeshWriters, MeshioReadsAllFiveFormats) {
  const fs::path dir = TempDir("hexmesh_io_meshio");
  const HexMesh m = Block(3, 2, 2);
  WriteAllFormats(m, dir);
  const std::string script =
      std::string(HEXMESH_SOURCE_DIR) + "/tests/cli/roundtrip_meshio.py";
  const std::string cmd = "/usr/bin/python3 " + script + " " + dir.string() +
                          " > " + (dir / "log.txt").string() + " 2>&1";
  const int rc = RunShell(cmd);
  const std::string log = ReadFile(dir / "log.txt");
  if (rc == 77 || rc == 127) HEX_REQUIRE_TOOL_OR_SKIP("meshio not importable: " << log);
  EXPECT_EQ(rc, 0) << cmd << "\n" << log;
  std::size_t ok = 0;
  for (std::size_t p = log.find("OK "); p != std::string::npos;
       p = log.find("OK ", p + 1))
    ++ok;
  EXPECT_EQ(ok, 5u) << log;
  fs::remove_all(dir);
}

TEST(MeshWriters, MeshioCheckDetectsAWrongFile) {
  // The checker must fail when a file disagrees with its summary (one node
  // moved).
  const fs::path dir = TempDir("hexmesh_io_meshio_bad");
  HexMesh m = Block(3, 2, 2);
  std::ofstream(dir / "block.vtk") << WriteVtk(m);
  m.positions[5] += 1e-6;
  std::ofstream(dir / "expected.json") << ExpectedJson(m);
  const std::string script =
      std::string(HEXMESH_SOURCE_DIR) + "/tests/cli/roundtrip_meshio.py";
  const int rc = RunShell("/usr/bin/python3 " + script + " " + dir.string() +
                          " > /dev/null 2>&1");
  if (rc == 77 || rc == 127) HEX_REQUIRE_TOOL_OR_SKIP("meshio not importable");
  EXPECT_EQ(rc, 1);
  fs::remove_all(dir);
}

TEST(MeshWriters, MeshioCheckFlagsMissingCellData) {
  // A .vtk file without its CELL_DATA (level, origin, scaled_jacobian) must be a mismatch,
  // not a pass with fewer fields checked.
  const fs::path dir = TempDir("hexmesh_io_meshio_nofields");
  const HexMesh m = Block(3, 2, 2);
  const std::string vtk = WriteVtk(m);
  const std::size_t cell_data = vtk.find("CELL_DATA");
  ASSERT_NE(cell_data, std::string::npos);
  std::ofstream(dir / "block.vtk") << vtk.substr(0, cell_data);
  std::ofstream(dir / "expected.json") << ExpectedJson(m);
  const std::string script =
      std::string(HEXMESH_SOURCE_DIR) + "/tests/cli/roundtrip_meshio.py";
  const std::string log_path = (dir / "log.txt").string();
  const int rc = RunShell("/usr/bin/python3 " + script + " " + dir.string() +
                          " > " + log_path + " 2>&1");
  const std::string log = ReadFile(dir / "log.txt");
  if (rc == 77 || rc == 127) HEX_REQUIRE_TOOL_OR_SKIP("meshio not importable: " << log);
  EXPECT_EQ(rc, 1) << log;
  for (const char* key : {"level_sum", "origin_sum", "sj_sum"})
    EXPECT_NE(log.find(key), std::string::npos) << key << " not flagged:\n" << log;
  fs::remove_all(dir);
}

TEST(MeshWriters, JudgeAcceptsConformingBlock) {
  const std::string judge = std::string(HEXMESH_SHARED_DIR) + "/eval/judge.py";
  if (!fs::exists(judge)) HEX_REQUIRE_TOOL_OR_SKIP("no judge at " << judge);
  const fs::path dir = TempDir("hexmesh_io_judge");
  const HexMesh m = Block(3, 2, 2);
  for (MeshFormat f :
       {MeshFormat::kVtk, MeshFormat::kVtu, MeshFormat::kMedit}) {
    const fs::path file = dir / (std::string("block.") + FormatExtension(f));
    std::ofstream(file, std::ios::binary) << WriteMesh(m, f);
    const fs::path out = dir / "judge.json";
    const int rc = RunShell("/usr/bin/python3 " + judge + " " + file.string() +
                            " > " + out.string() + " 2>/dev/null");
    if (rc == 127) HEX_REQUIRE_TOOL_OR_SKIP("no /usr/bin/python3");
    const std::string json = ReadFile(out);
    EXPECT_EQ(rc, 0) << json;
    EXPECT_NE(json.find("\"valid\": true"), std::string::npos) << file << "\n"
                                                               << json;
    EXPECT_NE(json.find("\"hexes\": 12,"), std::string::npos) << json;
    EXPECT_NE(json.find("\"nodes\": 36,"), std::string::npos) << json;
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hex::io
