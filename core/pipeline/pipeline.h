// The pipeline object: an STL in, options set, stages run one after another; each stage's
// result stays available for inspection (CLI --stage, the web views, the JS API). It holds
// no global state; everything it needs is passed in.
//
// Stages (in order): read -> features -> grid -> core -> matched -> final.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/pipeline/options.h"
#include "core/types.h"

namespace hex::pipeline {

enum class Stage : int { kRead = 0, kFeatures, kGrid, kCore, kMatched, kFinal };
inline constexpr int kStageCount = 6;

/// "read", "features", "grid", "core", "matched", "final"; "unknown" for a value out of range.
const char* StageName(Stage s);
/// Parses a stage name; false when unknown.
bool ParseStage(const std::string& name, Stage* out);
/// Whether this build of the core implements the stage.
bool StageAvailable(Stage s, const MeshOptions& o = {});

/// Called with (stage, fraction in [0, 1]); return false to cancel the run.
using ProgressFn = std::function<bool(Stage, double)>;

struct StageTiming {
  Stage stage;
  double seconds = 0;
};

/// Feature curves and corners as flat arrays (for viewers and the JS API).
struct FeatureView {
  std::size_t surfaces = 0;                 ///< number of SF
  std::vector<uint32_t> surface_id;         ///< #T, SF id per surface triangle
  std::vector<double> curve_points;         ///< 3 * #P polyline points of all curves
  std::vector<uint32_t> curve_offsets;      ///< #C + 1, curve c = points [off[c], off[c+1])
  std::vector<double> corners;              ///< 3 * #CV
  std::size_t feature_edges = 0;            ///< number of CL edges
};

class Pipeline {
 public:
  Pipeline();
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  /// Sets options (validated); stages that depend on a changed option are invalidated.
  Status SetOptions(const MeshOptions& options, std::string* message);
  const MeshOptions& Options() const;

  /// Takes an STL's bytes (copied) and a display name for messages; runs the read stage.
  /// Returns the read status; on error the previous model is dropped.
  Status Load(const uint8_t* bytes, std::size_t n, const std::string& name,
              const ProgressFn& progress = nullptr);

  /// Runs every stage up to and including `last` that is not already up to date. Stages
  /// this build does not have (StageAvailable) are skipped: the run ends at the last one
  /// it has, with kOk and the warning "stage_not_implemented". kCancelled when progress
  /// returned false (the pipeline stays usable; completed stages are kept).
  Status RunTo(Stage last, const ProgressFn& progress = nullptr);

  /// The last stage with a current result (kRead right after Load).
  Stage LastDone() const;
  /// The stage whose mesh a run up to `upto` hands out (the report's output_stage when
  /// upto is kFinal): the last one up to it that is done and has hexes, so a stage these
  /// options skip or a withdrawn fitted mesh (warning final_invalid) falls back to the one
  /// before; kGrid when none has.
  Stage OutputStage(Stage upto) const;

  /// Status and message of the last Load/RunTo.
  Status LastStatus() const;
  const std::string& LastMessage() const;

  /// True when `s` has a current result.
  bool Done(Stage s) const;

  const Surface& InputSurface() const;
  const SurfaceStats& InputStats() const;
  const FeatureView& Features() const;
  /// The hex mesh of stage grid, core, matched or final (empty if not run).
  const HexMesh& MeshOf(Stage s) const;
  /// Boundary quads (4 node indices each, outward) of MeshOf(s); computed once per stage
  /// result and kept until that stage is invalidated.
  const std::vector<uint32_t>& BoundaryQuadsOf(Stage s) const;

  const std::vector<StageTiming>& Timings() const;
  const std::vector<Warning>& Warnings() const;

  /// The --report JSON (documented in the README).
  std::string ReportJson() const;
  /// --dump-features VTK polydata (empty if the features stage has not run).
  std::string FeaturesVtk() const;
  /// --dump-field VTK polydata: refinement source points and the grid's target levels
  /// (empty if the grid stage has not run).
  std::string FieldVtk() const;


 /// Opaque stage state (core/pipeline/state.h); public only so the stage runners and the
  /// report writer, which live in their own files, can name it.
  struct State;

 private:
  std::unique_ptr<State> s_;
};

}  // namespace hex::pipeline
