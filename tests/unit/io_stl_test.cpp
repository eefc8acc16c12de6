// Tests for core/io/stl: every reader path, the error messages and the bad corpus.
// Read throughput is not measured here; tools/bench_stl.cpp measures it.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/io/stl.h"

namespace hex::io {
namespace {

using Tri = std::array<float, 9>;

const std::string kShared = HEXMESH_SHARED_DIR;

std::vector<uint8_t> Bytes(const std::string& s) {
  return {s.begin(), s.end()};
}

StlReadResult Read(const std::vector<uint8_t>& b,
                   const StlReadOptions& o = {}) {
  return ReadStl(b.data(), b.size(), o);
}

StlReadResult ReadText(const std::string& s, const StlReadOptions& o = {}) {
  return Read(Bytes(s), o);
}

/** Binary STL with the given 80-byte header prefix and triangles (normals
 * zero). */
std::vector<uint8_t> BinaryStl(const std::vector<Tri>& tris,
                               const std::string& header = "binary") {
  std::vector<uint8_t> b(84 + 50 * tris.size(), 0);
  std::memcpy(b.data(), header.data(),
              std::min<std::size_t>(80, header.size()));
  const uint32_t count = static_cast<uint32_t>(tris.size());
  for (int i = 0; i < 4; ++i)
    b[80 + i] = static_cast<uint8_t>(count >> (8 * i));
  for (std::size_t t = 0; t < tris.size(); ++t) {
    std::memcpy(&b[84 + 50 * t + 12], tris[t].data(), 36);
    b[84 + 50 * t + 48] = 0xAB;  // attribute bytes must be ignored
  }
  return b;
}

const std::vector<Tri> kTwo = {Tri{0, 0, 0, 1, 0, 0, 0, 1, 0},
                               Tri{1.5f, -2.25f, 3, 4, 5, 6, 7, 8, 9.5f}};

const char* kTextLf =
    "solid test\n"
    "  facet normal 0 0 1\n"
    "    outer loop\n"
    "      vertex 0 0 0\n"
    "      vertex 1 0 0\n"
    "      vertex 0 1 0\n"
    "    endloop\n"
    "  endfacet\n"
    "  facet normal 0 0 0\n"
    "    outer loop\n"
    "      vertex 1.5 -2.25 3\n"
    "      vertex 4 5 6\n"
    "      vertex 7 8 9.5\n"
    "    endloop\n"
    "  endfacet\n"
    "endsolid test\n";

std::string Replace(std::string s, const std::string& from,
                    const std::string& to) {
  for (std::size_t p = s.find(from); p != std::string::npos;
       p = s.find(from, p + to.size())) {
    s.replace(p, from.size(), to);
  }
  return s;
}

void ExpectCorners(const StlReadResult& r, const std::vector<Tri>& tris) {
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  ASSERT_EQ(r.soup.Count(), tris.size());
  for (std::size_t t = 0; t < tris.size(); ++t) {
    for (int i = 0; i < 9; ++i)
      EXPECT_EQ(r.soup.corners[9 * t + i], tris[t][i]) << t << "," << i;
  }
}

bool HasWarning(const StlReadResult& r, const std::string& code) {
  for (const Warning& w : r.warnings) {
    if (w.code == code) return true;
  }
  return false;
}

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << (haystack)

// ---------------------------------------------------------------------------------------
// Binary

TEST(StlBinary, ReadsCornersExactly) {
  const StlReadResult r = Read(BinaryStl(kTwo));
  ExpectCorners(r, kTwo);
  EXPECT_FALSE(r.soup.ascii);
  EXPECT_TRUE(r.warnings.empty());
}

TEST(StlBinary, SolidHeaderWithMatchingSizeIsBinary) {
  const StlReadResult r =
      Read(BinaryStl(kTwo, "solid model exported by a CAD tool"));
  ExpectCorners(r, kTwo);
  EXPECT_FALSE(r.soup.ascii);
  EXPECT_TRUE(HasWarning(r, "binary_solid_header"));
}

TEST(StlBinary, BomAndSpacesBeforeSolidHeaderStillBinary) {
  const StlReadResult r = Read(BinaryStl(kTwo, "\xEF\xBB\xBF  SOLID x"));
  ExpectCorners(r, kTwo);
}

TEST(StlBinary, TruncatedReportsBothCounts) {
  std::vector<uint8_t> b = BinaryStl(std::vector<Tri>(10, kTwo[1]));
  b.resize(84 + 50 * 4 + 7);
  const StlReadResult r = Read(b);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(
      r.message,
      "binary STL size mismatch: header says 10 triangles (584 bytes "
      "expected), file has 291 bytes (room for 4 triangles");
}

TEST(StlBinary, ExtraTrailingBytesAreMismatch) {
  std::vector<uint8_t> b = BinaryStl(kTwo);
  b.push_back(0);
  const StlReadResult r = Read(b);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "header says 2 triangles");
}

TEST(StlBinary, HugeHeaderCountDoesNotAllocate) {
  std::vector<uint8_t> b = BinaryStl(kTwo);
  b[80] = b[81] = b[82] = b[83] = 0xFF;
  const StlReadResult r = Read(b);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(
      r.message,
      "header says 4294967295 triangles (214748364834 bytes expected)");
}

TEST(StlBinary, ZeroTriangles) {
  const StlReadResult r = Read(BinaryStl({}));
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "no triangles");
}

TEST(StlBinary, TooManyTriangles) {
  StlReadOptions o;
  o.max_triangles = 5;
  const StlReadResult r = Read(BinaryStl(std::vector<Tri>(6, kTwo[0])), o);
  EXPECT_EQ(r.status, Status::kTooLarge);
  EXPECT_CONTAINS(r.message, "6 triangles");
  EXPECT_CONTAINS(r.message, "limit of 5");
  EXPECT_EQ(Read(BinaryStl(std::vector<Tri>(5, kTwo[0])), o).status,
            Status::kOk);
}

TEST(StlBinary, NonFiniteNamesTriangleAndVertex) {
  const float values[] = {std::numeric_limits<float>::quiet_NaN(),
                          std::numeric_limits<float>::infinity(),
                          -std::numeric_limits<float>::infinity()};
  for (float bad : values) {
    std::vector<Tri> tris(4, kTwo[1]);
    tris[2][7] = bad;  // triangle 2, vertex 2, y
    const StlReadResult r = Read(BinaryStl(tris));
    EXPECT_EQ(r.status, Status::kInvalidStl);
    EXPECT_CONTAINS(r.message, "non-finite coordinate");
    EXPECT_CONTAINS(r.message, "triangle 2 (vertex 2; both 0-based)");
    EXPECT_CONTAINS(r.message,
                    "byte offset " + std::to_string(84 + 100 + 12 + 24));
  }
}

TEST(StlBinary, NanInNormalIsIgnored) {
  std::vector<uint8_t> b = BinaryStl(kTwo);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&b[84], &nan, 4);
  ExpectCorners(Read(b), kTwo);
}

// ---------------------------------------------------------------------------------------
// ASCII

TEST(StlAscii, Lf) {
  const StlReadResult r = ReadText(kTextLf);
  ExpectCorners(r, kTwo);
  EXPECT_TRUE(r.soup.ascii);
  EXPECT_TRUE(r.warnings.empty());
}

TEST(StlAscii, CrlfAndLoneCr) {
  ExpectCorners(ReadText(Replace(kTextLf, "\n", "\r\n")), kTwo);
  ExpectCorners(ReadText(Replace(kTextLf, "\n", "\r")), kTwo);
}

TEST(StlAscii, TabsAndUppercaseKeywords) {
  std::string s = Replace(kTextLf, "solid", "SOLID");
  s = Replace(s, "facet normal", "FaCeT NORMAL");
  s = Replace(s, "vertex", "VERTEX");
  s = Replace(s, "outer loop", "OUTER LOOP");
  s = Replace(s, "endloop", "ENDLOOP");
  s = Replace(s, "endfacet", "EndFacet");
  s = Replace(s, "  ", "\t");
  s = Replace(s, " ", "\t \t");
  ASSERT_EQ(s.find("facet"), std::string::npos);
  ExpectCorners(ReadText(s), kTwo);
}

TEST(StlAscii, NumberForms) {
  const std::string s =
      "solid n\nfacet normal 0 0 0\nouter loop\n"
      "vertex 1.5E+02 -2.5e-3 .5\nvertex +5. 1e0 -0\nvertex 0.000001 12345678 "
      "3E2\n"
      "endloop\nendfacet\nendsolid";
  const StlReadResult r = ReadText(s);
  ExpectCorners(
      r, {Tri{150.0f, -2.5e-3f, 0.5f, 5, 1, -0.0f, 1e-6f, 12345678.0f, 300}});
  EXPECT_TRUE(std::signbit(r.soup.corners[5]));
}

TEST(StlAscii, FloatRoundingTiesToEven) {
  // 16777217 and 16777219 lie exactly halfway between neighbouring float32
  // values.
  const std::string s =
      "solid n\nfacet normal 0 0 0\nouter loop\n"
      "vertex 0.1 16777217 16777219\nvertex 0 0 0\nvertex 1 1 1\n"
      "endloop\nendfacet\nendsolid";
  const StlReadResult r = ReadText(s);
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  EXPECT_EQ(r.soup.corners[0], 0.1f);
  EXPECT_EQ(r.soup.corners[1], 16777216.0f);  // ties to even
  EXPECT_EQ(r.soup.corners[2], 16777220.0f);
}

TEST(StlAscii, MultipleSolidsAndEndsolidWithoutName) {
  const std::string block = kTextLf;
  const std::string s =
      block + "\n" + Replace(block, "endsolid test", "endsolid");
  const StlReadResult r = ReadText(s);
  std::vector<Tri> four = kTwo;
  four.insert(four.end(), kTwo.begin(), kTwo.end());
  ExpectCorners(r, four);
}

TEST(StlAscii, BomAndLeadingWhitespace) {
  ExpectCorners(ReadText("\xEF\xBB\xBF \r\n\t" + std::string(kTextLf)), kTwo);
}

TEST(StlAscii, FacetWithoutNormalAccepted) {
  ExpectCorners(ReadText(Replace(kTextLf, "facet normal 0 0 1", "facet")),
                kTwo);
}

TEST(StlAscii, MissingEndsolidIsAWarning) {
  const StlReadResult r = ReadText(Replace(kTextLf, "endsolid test\n", ""));
  ExpectCorners(r, kTwo);
  EXPECT_TRUE(HasWarning(r, "missing_endsolid"));
}

TEST(StlAscii, TrailingNulPaddingAccepted) {
  ExpectCorners(ReadText(std::string(kTextLf) + std::string(5, '\0')), kTwo);
}

TEST(StlAscii, MisspelledKeywordNamesLine) {
  const std::string s =
      Replace(kTextLf, "      vertex 4 5 6", "      vertx 4 5 6");
  const StlReadResult r = ReadText(s);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "line 12: expected 'vertex', found 'vertx'");
  // Same line number with CRLF line ends.
  EXPECT_CONTAINS(ReadText(Replace(s, "\n", "\r\n")).message, "line 12:");
}

TEST(StlAscii, OtherGrammarErrorsNameLine) {
  EXPECT_CONTAINS(ReadText(Replace(kTextLf, "outer loop", "outer lop")).message,
                  "line 3: expected 'loop', found 'lop'");
  EXPECT_CONTAINS(
      ReadText(Replace(kTextLf, "  endfacet\n  facet", "  endfacet\n  facte"))
          .message,
      "line 9: expected 'facet' or 'endsolid', found 'facte'");
  EXPECT_CONTAINS(
      ReadText(Replace(kTextLf, "vertex 4 5 6", "vertex 4 5,0 6")).message,
      "line 12: expected a number, found '5,0'");
  EXPECT_CONTAINS(ReadText(std::string(kTextLf) + "garbage\n").message,
                  "line 17: expected 'solid' or end of file, found 'garbage'");
  EXPECT_CONTAINS(ReadText(Replace(kTextLf, "    endloop\n  endfacet\nendsolid",
                                   "    endloop\nendsolid"))
                      .message,
                  "line 15: expected 'endfacet', found 'endsolid'");
}

TEST(StlAscii, WrongVertexCountNamesFacetLine) {
  const StlReadResult four =
      ReadText(Replace(kTextLf, "      vertex 0 1 0\n",
                       "      vertex 0 1 0\n      vertex 2 2 2\n"));
  EXPECT_EQ(four.status, Status::kInvalidStl);
  EXPECT_CONTAINS(four.message,
                  "line 7: facet starting at line 2 has more than 3 vertices");
  const StlReadResult two =
      ReadText(Replace(kTextLf, "      vertex 0 1 0\n", ""));
  EXPECT_EQ(two.status, Status::kInvalidStl);
  EXPECT_CONTAINS(
      two.message,
      "line 6: facet starting at line 2 has 2 vertices, expected 3");
}

TEST(StlAscii, TruncatedText) {
  const std::string s(kTextLf);
  const StlReadResult r = ReadText(s.substr(0, s.find("vertex 4 5 6") + 10));
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "line 12: expected a number, found end of file");
}

TEST(StlAscii, NonFiniteNamesTriangleAndLine) {
  for (const char* bad : {"nan", "NaN", "inf", "-Infinity", "1e39"}) {
    const StlReadResult r = ReadText(Replace(
        kTextLf, "vertex 7 8 9.5", std::string("vertex 7 ") + bad + " 9.5"));
    EXPECT_EQ(r.status, Status::kInvalidStl) << bad;
    EXPECT_CONTAINS(r.message, "line 13: non-finite coordinate");
    EXPECT_CONTAINS(r.message, "triangle 1 (vertex 2; both 0-based)");
  }
}

TEST(StlAscii, NoFacets) {
  const StlReadResult r = ReadText("solid empty\nendsolid empty\n");
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "no triangles");
}

TEST(StlAscii, TooManyTriangles) {
  StlReadOptions o;
  o.max_triangles = 1;
  const StlReadResult r = ReadText(kTextLf, o);
  EXPECT_EQ(r.status, Status::kTooLarge);
  EXPECT_CONTAINS(r.message, "limit of 1");
  EXPECT_CONTAINS(r.message, "line 9");
}

TEST(StlAscii, DamagedBinaryWithSolidHeaderReportsSizeMismatch) {
  std::vector<uint8_t> b =
      BinaryStl(std::vector<Tri>(3, kTwo[1]), "solid binary header");
  b.pop_back();
  const StlReadResult r = Read(b);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message,
                  "binary STL size mismatch: header says 3 triangles");
}

// ---------------------------------------------------------------------------------------
// Not STL

TEST(StlOther, Empty) {
  const StlReadResult r = ReadStl(nullptr, 0);
  EXPECT_EQ(r.status, Status::kEmptyInput);
  EXPECT_EQ(r.message, "empty file (0 bytes)");
}

TEST(StlOther, ShortGarbage) {
  const StlReadResult r = ReadText("hello world");
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "not an STL file");
  EXPECT_CONTAINS(r.message, "11 bytes, first bytes 68 65 6c 6c");
}

TEST(StlOther, LongGarbageIsSizeMismatch) {
  std::vector<uint8_t> b(1000);
  for (std::size_t i = 0; i < b.size(); ++i)
    b[i] = static_cast<uint8_t>(i * 7 + 3);
  const StlReadResult r = Read(b);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "binary STL size mismatch");
}

TEST(StlOther, PngIsNamed) {
  std::vector<uint8_t> png =
      Bytes(std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16));
  png.resize(300, 0x11);
  for (std::size_t n : {std::size_t{16}, png.size()}) {
    const StlReadResult r = ReadStl(png.data(), n);
    EXPECT_EQ(r.status, Status::kInvalidStl);
    EXPECT_CONTAINS(r.message, "not an STL file: looks like a PNG image");
  }
}

TEST(StlOther, MutatedInputsNeverCrash) {
  std::mt19937 rng(1234);
  const std::vector<uint8_t> seeds[] = {BinaryStl(kTwo), Bytes(kTextLf)};
  int ok = 0;
  for (int it = 0; it < 3000; ++it) {
    std::vector<uint8_t> b = seeds[it % 2];
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits && !b.empty(); ++e) {
      const std::size_t at = rng() % b.size();
      switch (rng() % 3) {
        case 0:
          b[at] = static_cast<uint8_t>(rng());
          break;
        case 1:
          b.erase(b.begin() + static_cast<long>(at));
          break;
        default:
          b.insert(b.begin() + static_cast<long>(at),
                   static_cast<uint8_t>(rng()));
          break;
      }
    }
    const StlReadResult r = Read(b);
    if (r.status == Status::kOk) {
      ++ok;
      EXPECT_EQ(r.soup.corners.size() % 9, 0u);
      for (float f : r.soup.corners) ASSERT_TRUE(std::isfinite(f));
    } else {
      EXPECT_FALSE(r.message.empty());
    }
  }
  EXPECT_GT(ok, 0);
}

// ---------------------------------------------------------------------------------------
// Files

TEST(StlFile, MissingFileNamesPathAndReason) {
  const StlReadResult r = ReadStlFile("/nonexistent/dir/model.stl");
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "/nonexistent/dir/model.stl");
  EXPECT_CONTAINS(r.message, "No such file or directory");
}

TEST(StlFile, DirectoryIsAnError) {
  const StlReadResult r = ReadStlFile("/");
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "'/'");
}

TEST(StlFile, FileMatchesMemory) {
  const std::string path = kShared + "/corpus/public/u_block.stl";
  std::ifstream in(path, std::ios::binary);
  const std::vector<uint8_t> b((std::istreambuf_iterator<char>(in)), {});
  const StlReadResult a = ReadStlFile(path), m = Read(b);
  ASSERT_EQ(a.status, Status::kOk) << a.message;
  EXPECT_EQ(a.soup.corners, m.soup.corners);
}

StlReadResult Bad(const std::string& name) {
  return ReadStlFile(kShared + "/corpus/bad/" + name);
}
StlReadResult Public(const std::string& name) {
  return ReadStlFile(kShared + "/corpus/public/" + name);
}

TEST(StlCorpus, EmptyFile) {
  const StlReadResult r = Bad("empty.stl");
  EXPECT_EQ(r.status, Status::kEmptyInput);
  EXPECT_CONTAINS(r.message, "empty file (0 bytes)");
}

TEST(StlCorpus, TruncatedAnchor) {
  const StlReadResult r = Bad("truncated_binary_anchor.stl");
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(
      r.message,
      "binary STL size mismatch: header says 1050 triangles (52584 bytes "
      "expected), file has 25101 bytes (room for 500 triangles");
}

TEST(StlCorpus, NanCube) {
  const StlReadResult r = Bad("nan_coords_cube.stl");
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_CONTAINS(r.message, "non-finite coordinate");
  EXPECT_CONTAINS(r.message, "in triangle ");
}

TEST(StlCorpus, SolidHeaderBinaryDragknob) {
  const StlReadResult r = Bad("solid_header_binary_dragknob.stl");
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  EXPECT_FALSE(r.soup.ascii);
  EXPECT_EQ(r.soup.Count(), 318u);
  EXPECT_EQ(r.soup.corners, Public("dragknob.stl").soup.corners);
}

TEST(StlCorpus, AsciiCrlfUBlockMatchesBinary) {
  const StlReadResult a = Bad("ascii_crlf_u_block.stl"),
                      b = Public("u_block.stl");
  ASSERT_EQ(a.status, Status::kOk) << a.message;
  ASSERT_EQ(b.status, Status::kOk) << b.message;
  EXPECT_TRUE(a.soup.ascii);
  ASSERT_EQ(a.soup.corners.size(), b.soup.corners.size());
  double worst = 0;
  for (std::size_t i = 0; i < a.soup.corners.size(); ++i) {
    worst = std::max(worst,
                     std::fabs(double(a.soup.corners[i]) - b.soup.corners[i]));
  }
  EXPECT_LE(worst, 1e-7);  // README: the same triangles to 1e-7
  RecordProperty("max_abs_difference", std::to_string(worst));
}

TEST(StlCorpus, AsciiNonmanifoldExample017Reads) {
  const StlReadResult r = Bad("nonmanifold_scad_example017.stl");
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  EXPECT_TRUE(r.soup.ascii);
  EXPECT_EQ(r.soup.Count(), 1240u);
}

TEST(StlCorpus, AllPublicModelsRead) {
  for (const char* name :
       {"anchor", "blobby", "cheburashka", "cube_meshed", "dragknob", "fan",
        "fandisk", "homer", "joint", "mech_test", "pinion", "rocker_arm",
        "scad_example001", "scad_example019", "scad_logo", "sphere", "spool",
        "spot", "u_block"}) {
    const StlReadResult r = Public(std::string(name) + ".stl");
    EXPECT_EQ(r.status, Status::kOk) << name << ": " << r.message;
    EXPECT_GT(r.soup.Count(), 0u) << name;
  }
}


}  // namespace
}  // namespace hex::io
