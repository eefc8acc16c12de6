// The memory estimate (core/pipeline/memory.h), the core stage's fragmentation measures
// (core.pieces, core.volume_fraction, warning core_fragmented) and messages meant for a
// person (no C++ names, advice that fits the cause), through Pipeline and the CLI.
#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "core/pipeline/cli.h"
#include "core/pipeline/memory.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"

namespace hex::pipeline {
namespace {

using Voxel = std::array<int, 3>;

/** Binary STL of the boundary of a set of unit voxels (outward quads, two triangles each). */
std::string VoxelStl(const std::set<Voxel>& voxels, double h = 1.0) {
  static const int kDir[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
  // Corners of the face on side d, counter-clockwise seen from outside.
  static const int kQuad[6][4][3] = {
      {{0, 0, 0}, {0, 0, 1}, {0, 1, 1}, {0, 1, 0}}, {{1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}},
      {{0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}}, {{0, 1, 0}, {0, 1, 1}, {1, 1, 1}, {1, 1, 0}},
      {{0, 0, 0}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0}}, {{0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}};
  std::string body;
  uint32_t n = 0;
  for (const Voxel& v : voxels)
    for (int d = 0; d < 6; ++d) {
      if (voxels.count({v[0] + kDir[d][0], v[1] + kDir[d][1], v[2] + kDir[d][2]})) continue;
      for (int t = 0; t < 2; ++t) {
        const int c[3] = {0, 1 + t, 2 + t};
        float rec[12] = {0};
        for (int k = 0; k < 3; ++k)
          for (int a = 0; a < 3; ++a)
            rec[3 + 3 * k + a] = static_cast<float>(h * (v[a] + kQuad[d][c[k]][a]));
        body.append(reinterpret_cast<const char*>(rec), 48);
        body.append(2, '\0');
        ++n;
      }
    }
  std::string b(84, '\0');
  std::memcpy(&b[80], &n, 4);
  return b + body;
}

std::set<Voxel> Block(int x0, int x1, int y1, int z1) {
  std::set<Voxel> s;
  for (int x = x0; x < x1; ++x)
    for (int y = 0; y < y1; ++y)
      for (int z = 0; z < z1; ++z) s.insert({x, y, z});
  return s;
}

/** Two 6x6x6 blocks joined by a bar one voxel thick (one body). */
std::set<Voxel> Dumbbell() {
  std::set<Voxel> s = Block(0, 6, 6, 6), right = Block(10, 16, 6, 6);
  s.insert(right.begin(), right.end());
  for (int x = 6; x < 10; ++x) s.insert({x, 2, 2});
  return s;
}

Status RunModel(Pipeline& p, const std::string& stl, const std::map<std::string, std::string>& opts) {
  MeshOptions o;
  std::string msg;
  for (const auto& [k, v] : opts) EXPECT_EQ(SetOption(o, k, v, &msg), Status::kOk) << msg;
  EXPECT_EQ(p.SetOptions(o, &msg), Status::kOk) << msg;
  Status st = p.Load(reinterpret_cast<const uint8_t*>(stl.data()), stl.size(), "model.stl");
  return st == Status::kOk ? p.RunTo(Stage::kCore) : st;
}

bool HasWarning(const Pipeline& p, const std::string& code) {
  for (const Warning& w : p.Warnings())
    if (w.code == code) return true;
  return false;
}

TEST(MemoryTest, MaxGridCellsFollowsLevelAndBudget) {
  MeshOptions o;
  o.max_level = 3;
  o.max_cells = 5e6;
  EXPECT_DOUBLE_EQ(MaxGridCells(100, o), 100.0 * 27 * 27 * 27);
  o.max_cells = 1e6;  // level 3 (1.97M) is over the budget: level 2
  EXPECT_DOUBLE_EQ(MaxGridCells(100, o), 100.0 * 27 * 27);
  EXPECT_GT(EstimateBytes(1e6, Stage::kCore), EstimateBytes(1e6, Stage::kGrid));
  EXPECT_GT(EstimateBytes(1e6, Stage::kCore, 1.0), EstimateBytes(1e6, Stage::kCore, 0.2));
  EXPECT_GT(AvailableBytes(), 1e8);
}

TEST(MemoryTest, AdviceNamesTheOptionThatIsTheLimit) {
  MeshOptions o;
  std::string msg;
  o.max_level = 2;  // defaults: 700 coarse cells x 729 = 510k cells fit in 1 GB
  EXPECT_EQ(CheckGridMemory(700, 1.0, o, 1e9, &msg), Status::kOk);
  o.max_level = 3;  // 13.8M cells, set by --max-level (the budget 40M is not reached)
  o.max_cells = 4e7;
  ASSERT_EQ(CheckGridMemory(700, 1.0, o, 3.2e9, &msg), Status::kTooLarge);
  EXPECT_NE(msg.find("lower --max-level to 2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("13778100 grid cells"), std::string::npos) << msg;
  EXPECT_NE(msg.find(" GB"), std::string::npos) << msg;
  o.max_level = 4;  // level 4 is over --max-cells: the budget is the limit
  ASSERT_EQ(CheckGridMemory(700, 1.0, o, 3.2e9, &msg), Status::kTooLarge);
  EXPECT_NE(msg.find("lower --max-cells to "), std::string::npos) << msg;
  EXPECT_EQ(msg.find("--max-level"), std::string::npos) << msg;
}

TEST(MemoryTest, PipelineStopsEarlyWithTooLarge) {
  Pipeline p;
  auto t0 = std::chrono::steady_clock::now();
  Status st = RunModel(p, VoxelStl(Block(0, 3, 3, 3)), {{"max-level", "6"}, {"max-cells", "2e9"}});
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(st, Status::kTooLarge) << p.LastMessage();
  EXPECT_LT(s, 5.0) << "the check must come before the grid is allocated";
  EXPECT_NE(p.LastMessage().find("this run may need about"), std::string::npos) << p.LastMessage();
  EXPECT_NE(p.ReportJson().find("\"status\":\"too_large\""), std::string::npos);
}

TEST(MemoryTest, CliExitsTwoWithTheMessage) {
  std::map<std::string, std::string> files = {{"in.stl", VoxelStl(Block(0, 3, 3, 3))}};
  std::string err;
  CliIo io;
  io.read_file = [&](const std::string& path, std::string* b, std::string*) { *b = files[path]; return true; };
  io.write_file = [&](const std::string& path, const std::string& d, std::string*) { files[path] = d; return true; };
  io.err = [&](const std::string& t) { err += t; };
  io.out = [](const std::string&) {};
  int code = RunCommandLine({"in.stl", "-o", "out.vtk", "--max-level", "6", "--max-cells", "2e9"}, io);
  EXPECT_EQ(code, 2);
  EXPECT_NE(err.find("hexmesh: error: this run may need about"), std::string::npos) << err;
  EXPECT_EQ(files.count("out.vtk"), 0u);
}

TEST(CoreStatsTest, ThinBarLostIsWarned) {
  Pipeline p;
  // Cells 1.4 wide: each 6-wide block keeps cells, the 1-wide bar keeps none.
  ASSERT_EQ(RunModel(p, VoxelStl(Dumbbell()), {{"size", "1.4"}, {"max-level", "0"}}), Status::kOk)
      << p.LastMessage();
  const std::string r = p.ReportJson();
  EXPECT_NE(r.find("\"pieces\":2"), std::string::npos) << r;
  EXPECT_NE(r.find("\"bodies\":1"), std::string::npos) << r;
  EXPECT_TRUE(HasWarning(p, "core_fragmented")) << r;
}

TEST(CoreStatsTest, SolidBlockIsOnePieceWithNoWarning) {
  Pipeline p;
  ASSERT_EQ(RunModel(p, VoxelStl(Block(0, 6, 6, 6)), {{"size", "0.5"}, {"max-level", "0"}}), Status::kOk)
      << p.LastMessage();
  const std::string r = p.ReportJson();
  EXPECT_NE(r.find("\"pieces\":1"), std::string::npos) << r;
  EXPECT_NE(r.find("\"volume_fraction\":"), std::string::npos) << r;
  EXPECT_FALSE(HasWarning(p, "core_fragmented")) << r;
}

TEST(CoreStatsTest, LittleVolumeKeptIsWarned) {
  Pipeline p;
  // A 10 x 10 x 1 plate under cells 0.5 wide: one layer of 0.5 is kept across its
  // thickness (361 cells, 45 % of the volume), in one piece.
  ASSERT_EQ(RunModel(p, VoxelStl(Block(0, 10, 10, 1)), {{"size", "0.5"}, {"max-level", "0"}}),
            Status::kOk) << p.LastMessage();
  const std::string r = p.ReportJson();
  std::size_t at = r.find("\"volume_fraction\":");
  ASSERT_NE(at, std::string::npos);
  double fraction = std::stod(r.substr(at + 18));
  EXPECT_GT(fraction, 0.2) << r;
  EXPECT_LT(fraction, 0.5) << r;
  EXPECT_NE(r.find("\"pieces\":1"), std::string::npos) << r;
  EXPECT_TRUE(HasWarning(p, "core_fragmented")) << r;
}

TEST(CoreStatsTest, OpenSurfaceThatFallsApartIsRejected) {
  std::string stl = VoxelStl(Dumbbell());
  uint32_t n = 0;
  std::memcpy(&n, &stl[80], 4);
  --n;  // drop the last triangle: 3 open edges
  std::memcpy(&stl[80], &n, 4);
  stl.resize(stl.size() - 50);
  Pipeline p;
  EXPECT_EQ(RunModel(p, stl, {{"size", "1.4"}, {"max-level", "0"}}), Status::kInvalidStl);
  EXPECT_NE(p.LastMessage().find("inside cannot be decided"), std::string::npos) << p.LastMessage();
  EXPECT_NE(p.LastMessage().find("3 open edges"), std::string::npos) << p.LastMessage();
}

// The open elephant (refused) and the open teapot are run by tests/cli/cli_test.py with the
// rest of the bad corpus; at the defaults each takes minutes, too long for a unit test.

TEST(MessagesTest, NoCppNamesAndAdviceFitsTheCause) {
  Pipeline p;
  EXPECT_EQ(RunModel(p, VoxelStl(Block(0, 3, 3, 3)), {{"max-triangles", "5"}}), Status::kTooLarge);
  EXPECT_EQ(p.LastMessage().find("::"), std::string::npos) << p.LastMessage();
  EXPECT_NE(p.LastMessage().find("--max-triangles"), std::string::npos) << p.LastMessage();
  // Cells far larger than the model at --max-level 0: the level is the limit.
  Pipeline q;
  EXPECT_EQ(RunModel(q, VoxelStl(Block(0, 3, 3, 3)), {{"size", "4"}, {"max-level", "0"}}),
            Status::kEmptyInput);
  EXPECT_NE(q.LastMessage().find("raise --max-level"), std::string::npos) << q.LastMessage();
}

TEST(OptionRangeTest, MatchesWhatSetOptionRefuses) {
  double lo = 0, hi = 0;
  std::string text, msg;
  ASSERT_TRUE(OptionRange("maxCells", &lo, &hi, &text));
  EXPECT_EQ(lo, 1);
  MeshOptions o;
  EXPECT_EQ(SetOption(o, "max-cells", "0", &msg), Status::kInvalidOption);
  EXPECT_NE(msg.find(text), std::string::npos) << msg << " vs " << text;
  EXPECT_FALSE(OptionRange("sizing", &lo, &hi, &text));
  for (const char* bad : {"abc", "1e", "--5"})
    EXPECT_EQ(SetOption(o, "alpha", bad, &msg), Status::kInvalidOption) << bad;
}

}  // namespace
}  // namespace hex::pipeline
