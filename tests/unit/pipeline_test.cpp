#include <gtest/gtest.h>

#include <cstring>
#include <map>

#include "core/pipeline/cli.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"

namespace hex::pipeline {
namespace {

/** Binary STL of the box [0,2]x[0,1]x[0,1] (12 outward triangles). */
std::string BoxStl() {
  const float v[8][3] = {{0, 0, 0}, {2, 0, 0}, {0, 1, 0}, {2, 1, 0},
                         {0, 0, 1}, {2, 0, 1}, {0, 1, 1}, {2, 1, 1}};
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {1, 3, 7, 5}, {0, 4, 6, 2}};
  std::string b(84, '\0');
  uint32_t n = 12;
  std::memcpy(&b[80], &n, 4);
  for (const auto& q : quads)
    for (int t = 0; t < 2; ++t) {
      int c[3] = {q[0], q[1 + t], q[2 + t]};
      float rec[12] = {0};
      for (int k = 0; k < 3; ++k) std::memcpy(rec + 3 + 3 * k, v[c[k]], 12);
      b.append(reinterpret_cast<const char*>(rec), 48);
      b.append(2, '\0');
    }
  return b;
}

/** In-memory file system for RunCommandLine. */
struct FakeFs {
  std::map<std::string, std::string> files;
  std::string err, out;
  CliIo Io() {
    CliIo io;
    io.read_file = [this](const std::string& p, std::string* b, std::string* e) {
      auto it = files.find(p);
      if (it == files.end()) return *e = "No such file or directory", false;
      *b = it->second;
      return true;
    };
    io.write_file = [this](const std::string& p, const std::string& d, std::string*) {
      files[p] = d;
      return true;
    };
    io.err = [this](const std::string& s) { err += s; };
    io.out = [this](const std::string& s) { out += s; };
    return io;
  }
};

TEST(OptionsTest, BothSpellingsAndRangeChecks) {
  MeshOptions o;
  std::string msg;
  EXPECT_EQ(SetOption(o, "feature-angle", "45", &msg), Status::kOk);
  EXPECT_EQ(o.feature_angle, 45);
  EXPECT_EQ(SetOption(o, "maxLevel", "3", &msg), Status::kOk);
  EXPECT_EQ(o.max_level, 3);
  EXPECT_EQ(SetOption(o, "max-level", "2.5", &msg), Status::kInvalidOption);
  EXPECT_NE(msg.find("max-level"), std::string::npos);
  EXPECT_EQ(SetOption(o, "alpha", "-1", &msg), Status::kInvalidOption);
  EXPECT_EQ(SetOption(o, "alpha", "nan", &msg), Status::kInvalidOption);
  EXPECT_EQ(SetOption(o, "no-such", "1", &msg), Status::kInvalidOption);
  o.min_layers = 0;
  EXPECT_EQ(ValidateOptions(o, &msg), Status::kInvalidOption);
}

TEST(PipelineTest, StageNamesRoundTripAndOutOfRangeIsUnknown) {
  for (int i = 0; i < kStageCount; ++i) {
    Stage st;
    ASSERT_TRUE(ParseStage(StageName(static_cast<Stage>(i)), &st));
    EXPECT_EQ(static_cast<int>(st), i);
  }
  EXPECT_STREQ(StageName(static_cast<Stage>(kStageCount)), "unknown");
  EXPECT_STREQ(StageName(static_cast<Stage>(-1)), "unknown");
}

TEST(PipelineTest, RunsToCoreAndReusesStages) {
  std::string stl = BoxStl();
  Pipeline p;
  ASSERT_EQ(p.Load(reinterpret_cast<const uint8_t*>(stl.data()), stl.size(), "box.stl"),
            Status::kOk);
  ASSERT_EQ(p.RunTo(Stage::kCore), Status::kOk) << p.LastMessage();
  EXPECT_TRUE(p.Done(Stage::kCore));
  EXPECT_GT(p.MeshOf(Stage::kCore).HexCount(), 0u);
  EXPECT_EQ(p.Features().surfaces, 6u);
  // Changing the feature angle invalidates features onwards but keeps the read stage.
  MeshOptions o = p.Options();
  o.feature_angle = 10;
  std::string msg;
  ASSERT_EQ(p.SetOptions(o, &msg), Status::kOk);
  EXPECT_TRUE(p.Done(Stage::kRead));
  EXPECT_FALSE(p.Done(Stage::kFeatures));
  EXPECT_FALSE(p.Done(Stage::kCore));
  ASSERT_EQ(p.RunTo(Stage::kFinal), Status::kOk);
  EXPECT_EQ(p.LastDone(), Stage::kFinal);  // the default runs every stage
  bool warned = false;
  for (const Warning& w : p.Warnings()) warned |= w.code == "stage_not_implemented";
  EXPECT_FALSE(warned);
  // With boundary-matching 0 a run to the final stage ends at the core, with a warning.
  o.boundary_matching = 0;
  ASSERT_EQ(p.SetOptions(o, &msg), Status::kOk);
  EXPECT_TRUE(p.Done(Stage::kGrid));
  EXPECT_FALSE(p.Done(Stage::kCore));
  ASSERT_EQ(p.RunTo(Stage::kFinal), Status::kOk);
  EXPECT_EQ(p.LastDone(), Stage::kCore);
  for (const Warning& w : p.Warnings()) warned |= w.code == "stage_not_implemented";
  EXPECT_TRUE(warned);
}

TEST(PipelineTest, CancelLeavesItUsable) {
  std::string stl = BoxStl();
  Pipeline p;
  ASSERT_EQ(p.Load(reinterpret_cast<const uint8_t*>(stl.data()), stl.size(), "box.stl"),
            Status::kOk);
  Status st = p.RunTo(Stage::kCore, [](Stage s, double) { return s != Stage::kGrid; });
  EXPECT_EQ(st, Status::kCancelled);
  EXPECT_FALSE(p.Done(Stage::kGrid));
  EXPECT_EQ(p.RunTo(Stage::kCore), Status::kOk);
  EXPECT_TRUE(p.Done(Stage::kCore));
}

TEST(PipelineTest, BadBytesThenGoodBytes) {
  Pipeline p;
  const uint8_t junk[] = {'h', 'e', 'l', 'l', 'o'};
  EXPECT_NE(p.Load(junk, sizeof junk, "junk.stl"), Status::kOk);
  EXPECT_NE(p.LastMessage().find("junk.stl"), std::string::npos);
  EXPECT_NE(p.RunTo(Stage::kCore), Status::kOk);
  std::string stl = BoxStl();
  ASSERT_EQ(p.Load(reinterpret_cast<const uint8_t*>(stl.data()), stl.size(), "box.stl"),
            Status::kOk);
  EXPECT_EQ(p.RunTo(Stage::kCore), Status::kOk);
}

TEST(PipelineTest, TinySizeIsRefusedBeforeAllocating) {
  std::string stl = BoxStl();
  Pipeline p;
  ASSERT_EQ(p.Load(reinterpret_cast<const uint8_t*>(stl.data()), stl.size(), "box.stl"),
            Status::kOk);
  MeshOptions o;
  o.size = 1e-12;
  std::string msg;
  ASSERT_EQ(p.SetOptions(o, &msg), Status::kOk);
  EXPECT_EQ(p.RunTo(Stage::kCore), Status::kTooManyCells);
  EXPECT_NE(p.LastMessage().find("--size"), std::string::npos) << p.LastMessage();
  EXPECT_EQ(p.MeshOf(Stage::kGrid).HexCount(), 0u);
}

TEST(PipelineTest, FailedRunsLeaveNoStaleResults) {
  std::string stl = BoxStl();
  Pipeline p;
  ASSERT_EQ(p.Load(reinterpret_cast<const uint8_t*>(stl.data()), stl.size(), "box.stl"),
            Status::kOk);
  ASSERT_EQ(p.RunTo(Stage::kCore), Status::kOk);
  ASSERT_GT(p.MeshOf(Stage::kCore).HexCount(), 0u);
  MeshOptions o;
  o.max_cells = 10;
  std::string msg;
  ASSERT_EQ(p.SetOptions(o, &msg), Status::kOk);
  EXPECT_EQ(p.RunTo(Stage::kCore), Status::kTooManyCells);
  EXPECT_EQ(p.MeshOf(Stage::kGrid).HexCount(), 0u);
  EXPECT_EQ(p.MeshOf(Stage::kCore).HexCount(), 0u);
  const uint8_t junk[] = {'x'};
  EXPECT_NE(p.Load(junk, 1, "junk.stl"), Status::kOk);
  EXPECT_EQ(p.InputSurface().TriangleCount(), 0u);
  EXPECT_EQ(p.Features().surfaces, 0u);
}

TEST(CliTest, MeshesAndReports) {
  FakeFs fs;
  fs.files["box.stl"] = BoxStl();
  int code = RunCommandLine({"box.stl", "-o", "box.vtk", "--report", "r.json", "--max-level",
                             "1"}, fs.Io());
  ASSERT_EQ(code, 0) << fs.err;
  ASSERT_TRUE(fs.files.count("box.vtk"));
  const std::string& r = fs.files["r.json"];
  for (const char* key : {"\"input\"", "\"triangles\":12", "\"stages\"", "\"mesh\"",
                          "\"quality\"", "\"min_scaled_jacobian\"", "\"warnings\"",
                          "\"unused_options\""})
    EXPECT_NE(r.find(key), std::string::npos) << key << " in " << r;
  EXPECT_NE(fs.err.find("hexmesh: core"), std::string::npos);
}

TEST(CliTest, ErrorsExitTwoAndWriteNothing) {
  FakeFs fs;
  fs.files["bad.stl"] = "solid x\n facet normal 0 0 1\n outer loop\n vertex 0 0\n";
  EXPECT_EQ(RunCommandLine({"bad.stl", "-o", "bad.vtk"}, fs.Io()), 2);
  EXPECT_EQ(fs.err.rfind("hexmesh: error:", 0), 0u) << fs.err;
  EXPECT_FALSE(fs.files.count("bad.vtk"));
  FakeFs fs2;
  EXPECT_EQ(RunCommandLine({"none.stl", "-o", "x.vtk"}, fs2.Io()), 2);
  EXPECT_EQ(RunCommandLine({"none.stl"}, fs2.Io()), 2);
  EXPECT_EQ(RunCommandLine({"--help"}, fs2.Io()), 0);
  EXPECT_NE(fs2.out.find("--feature-angle"), std::string::npos);
}

// The stage name alone must give exit 2: the model is readable and meshes with a real stage.
TEST(CliTest, UnknownOrNonMeshStageIsRejectedOnAReadableModel) {
  FakeFs ok;
  ok.files["box.stl"] = BoxStl();
  ASSERT_EQ(RunCommandLine({"box.stl", "-o", "x.vtk", "--stage", "core", "--max-level", "1"}, ok.Io()),
            0) << ok.err;
  ASSERT_TRUE(ok.files.count("x.vtk"));
  for (const char* stage : {"bogus", "features", "read"}) {
    SCOPED_TRACE(stage);
    FakeFs fs;
    fs.files["box.stl"] = BoxStl();
    EXPECT_EQ(RunCommandLine({"box.stl", "-o", "x.vtk", "--stage", stage, "--max-level", "1"}, fs.Io()),
              2);
    EXPECT_EQ(fs.err.rfind("hexmesh: error:", 0), 0u) << fs.err;
    EXPECT_NE(fs.err.find("--stage"), std::string::npos) << fs.err;
    EXPECT_NE(fs.err.find(stage), std::string::npos) << fs.err;
    EXPECT_FALSE(fs.files.count("x.vtk"));
  }
}

}  // namespace
}  // namespace hex::pipeline
