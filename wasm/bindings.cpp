// Embind bindings of the hexmesh core: the pipeline object stage by stage, the
// option table, the mesh writers and the shared command line. Declarative only:
// conversions live in wasm/convert.h, algorithms in core/.
//
// Sessions. A Pipeline keeps each stage's result between calls (re-meshing
// after an option change re-runs only the invalidated stages), so it must live
// in C++ across calls. Rather than an Embind class_ (whose objects JS must
// .delete() by hand), a session is an integer handle: _createSession() -> id,
// every call takes the id, and _disposeSession(id) frees the pipeline and all
// its results at once. The JS layer (web/lib/hexmesher.js) owns one session per
// HexMesher and disposes it in HexMesher.dispose().
//
// Errors. No C++ exception crosses into JS: each call returns {status, message}
// (status = StatusName: 'ok', 'invalid_stl', 'cancelled', ...) or, for readers,
// null when the session or the result does not exist. A failed call leaves the
// session usable.
//
// JS names start with '_' (internal, wrapped by web/lib/hexmesher.js), as
// STYLE.md asks.
//
// For tests: _liveHeapBytes() is the number of bytes the C++ side holds in
// malloc'd blocks (new/delete go through malloc) right now, from dlmalloc's
// mallinfo(). Unlike HEAP8.buffer.byteLength, which only grows and in large
// steps, it falls back when memory is freed, so a leak shows as a difference.
#include <emscripten/bind.h>
#include <malloc.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/io/mesh_writers.h"
#include "core/pipeline/cli.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "wasm/convert.h"

namespace hex::wasm {
namespace {

using pipeline::Pipeline;
using pipeline::Stage;

/** The live sessions; function-local so there is no static-initialisation order
 * issue. */
std::map<int, std::unique_ptr<Pipeline>>& Sessions() {
  static std::map<int, std::unique_ptr<Pipeline>> sessions;
  return sessions;
}

/** Null when `id` is not a live session. */
Pipeline* Find(int id) {
  auto it = Sessions().find(id);
  return it == Sessions().end() ? nullptr : it->second.get();
}

val NoSession(int id) {
  return StatusOut(Status::kInvalidOption,
                   "no hexmesh session " + std::to_string(id) + " (disposed?)");
}

/** Parses a stage name; mesh_only restricts to grid, core, matched, final. */
bool StageFromName(const std::string& name, bool mesh_only, Stage* out) {
  if (!pipeline::ParseStage(name, out)) return false;
  return !mesh_only || static_cast<int>(*out) >= static_cast<int>(Stage::kGrid);
}

val UnknownStage(const std::string& name) {
  return StatusOut(
      Status::kInvalidOption,
      "unknown stage '" + name + "' (features, grid, core, matched, final)");
}

/** Runs `body` (returning a status val), turning any C++ exception into
 * kInternal. */
template <typename Body>
val Guarded(const char* what, Body body) {
  try {
    return body();
  } catch (const std::exception& e) {
    return StatusOut(Status::kInternal, std::string(what) + ": " + e.what());
  } catch (...) {
    return StatusOut(Status::kInternal,
                     std::string(what) + ": unknown exception");
  }
}

int CreateSession() {
  static int next_id = 1;
  Sessions()[next_id] = std::make_unique<Pipeline>();
  return next_id++;
}

bool DisposeSession(int id) { return Sessions().erase(id) > 0; }

/** pairs: [[name, text], ...] applied over the defaults (CLI or JS option
 * names). */
val SetOptions(int id, val pairs) {
  return Guarded("setOptions", [&] {
    Pipeline* p = Find(id);
    if (!p) return NoSession(id);
    pipeline::MeshOptions options;
    std::string message;
    const int n = pairs["length"].as<int>();
    for (int i = 0; i < n; ++i) {
      val pair = pairs[i];
      Status s = pipeline::SetOption(options, pair[0].as<std::string>(),
                                     pair[1].as<std::string>(), &message);
      if (s != Status::kOk) return StatusOut(s, message);
    }
    Status s = p->SetOptions(options, &message);
    return StatusOut(s, s == Status::kOk ? "" : message);
  });
}

/** Loads STL bytes (Uint8Array) and runs the read stage. */
val Load(int id, val bytes, std::string name) {
  return Guarded("load", [&] {
    Pipeline* p = Find(id);
    if (!p) return NoSession(id);
    const std::string data = BytesIn(bytes);
    Status s = p->Load(reinterpret_cast<const uint8_t*>(data.data()),
                       data.size(), name);
    return StatusOut(s, p->LastMessage());
  });
}

/** Adapts a JS function(stage, fraction) to ProgressFn; it cancels by returning
 * false. */
pipeline::ProgressFn ProgressFromJs(val fn) {
  if (fn.isNull() || fn.isUndefined()) return nullptr;
  return [fn](Stage stage, double fraction) {
    return !fn(std::string(pipeline::StageName(stage)), fraction).isFalse();
  };
}

/** Runs every stage up to `stage_name`; progress may be null. */
val RunTo(int id, std::string stage_name, val progress) {
  return Guarded("runTo", [&] {
    Pipeline* p = Find(id);
    if (!p) return NoSession(id);
    Stage stage;
    if (!StageFromName(stage_name, false, &stage))
      return UnknownStage(stage_name);
    Status s = p->RunTo(stage, ProgressFromJs(progress));
    return StatusOut(s, s == Status::kOk ? "" : p->LastMessage());
  });
}

bool StageAvailable(std::string stage_name) {
  Stage stage;
  return pipeline::ParseStage(stage_name, &stage) &&
         pipeline::StageAvailable(stage);
}

/** As StageAvailable, with the options of session id (boundary-matching). */
bool SessionStageAvailable(int id, std::string stage_name) {
  Pipeline* p = Find(id);
  Stage stage;
  return p && pipeline::ParseStage(stage_name, &stage) &&
         pipeline::StageAvailable(stage, p->Options());
}

bool StageDone(int id, std::string stage_name) {
  Pipeline* p = Find(id);
  Stage stage;
  return p && pipeline::ParseStage(stage_name, &stage) && p->Done(stage);
}

val SurfaceOf(int id) {
  Pipeline* p = Find(id);
  if (!p || !p->Done(Stage::kRead)) return val::null();
  return SurfaceOut(p->InputSurface());
}

val FeaturesOf(int id) {
  Pipeline* p = Find(id);
  if (!p || !p->Done(Stage::kFeatures)) return val::null();
  return FeaturesOut(p->Features());
}

val MeshOf(int id, std::string stage_name) {
  Pipeline* p = Find(id);
  Stage stage;
  if (!p || !StageFromName(stage_name, true, &stage) || !p->Done(stage))
    return val::null();
  return MeshOut(p->MeshOf(stage), p->BoundaryQuadsOf(stage));
}

std::string ReportJson(int id) {
  Pipeline* p = Find(id);
  return p ? p->ReportJson() : std::string();
}

val WarningsOf(int id) {
  Pipeline* p = Find(id);
  return p ? WarningsOut(p->Warnings()) : val::array();
}

val TimingsOf(int id) {
  Pipeline* p = Find(id);
  return p ? TimingsOut(p->Timings()) : val::array();
}

/** {status, message, bytes: Uint8Array} with the stage's mesh in `format` (vtk,
   vtu, mesh, msh, inp). */
val ExportMesh(int id, std::string stage_name, std::string format) {
  return Guarded("exportMesh", [&] {
    Pipeline* p = Find(id);
    if (!p) return NoSession(id);
    Stage stage;
    if (!StageFromName(stage_name, true, &stage))
      return UnknownStage(stage_name);
    io::MeshFormat f;
    if (!io::FormatFromPath("mesh." + format, &f)) {
      return StatusOut(
          Status::kInvalidOption,
          "unknown mesh format '" + format + "' (vtk, vtu, mesh, msh, inp)");
    }
    if (!p->Done(stage)) {
      return StatusOut(Status::kEmptyInput,
                       "stage " + stage_name + " has not been run");
    }
    val r = StatusOut(Status::kOk, "");
    r.set("bytes", BytesOut(io::WriteMesh(p->MeshOf(stage), f)));
    return r;
  });
}

/** The shared command line (core/pipeline/cli.h) over JS I/O callbacks:
    io.readFile(path) -> Uint8Array, or a string = error message;
    io.writeFile(path, Uint8Array view valid during the call) -> undefined, or
   error string; io.err(text), io.out(text). Returns the exit status. */
int RunCommandLine(val args, val io) {
  pipeline::CliIo cli;
  cli.read_file = [io](const std::string& path, std::string* bytes,
                       std::string* error) {
    val r = io.call<val>("readFile", path);
    if (r.isString()) {
      *error = r.as<std::string>();
      return false;
    }
    *bytes = BytesIn(r);
    return true;
  };
  cli.write_file = [io](const std::string& path, const std::string& data,
                        std::string* error) {
    const auto* p = reinterpret_cast<const uint8_t*>(data.data());
    val r =
        io.call<val>("writeFile", path, val(typed_memory_view(data.size(), p)));
    if (r.isString()) *error = r.as<std::string>();
    return !r.isString();
  };
  cli.err = [io](const std::string& text) { io.call<void>("err", text); };
  cli.out = [io](const std::string& text) { io.call<void>("out", text); };
  try {
    return pipeline::RunCommandLine(
        emscripten::vecFromJSArray<std::string>(args), cli);
  } catch (const std::exception& e) {
    cli.err(std::string("hexmesh: internal error: ") + e.what() + "\n");
  } catch (...) {
    cli.err("hexmesh: internal error: unknown exception\n");
  }
  return 1;
}

/** Bytes in use in malloc'd blocks (dlmalloc mallinfo().uordblks), for leak tests. */
double LiveHeapBytes() { return static_cast<double>(mallinfo().uordblks); }

}  // namespace
}  // namespace hex::wasm

EMSCRIPTEN_BINDINGS(hexmesh) {
  using namespace emscripten;
  using namespace hex::wasm;
  function("_createSession", &CreateSession);
  function("_disposeSession", &DisposeSession);
  function("_setOptions", &SetOptions);
  function("_load", &Load);
  function("_runTo", &RunTo);
  function("_stageAvailable", &StageAvailable);
  function("_stageDone", &StageDone);
  function("_sessionStageAvailable", &SessionStageAvailable);
  function("_surface", &SurfaceOf);
  function("_features", &FeaturesOf);
  function("_mesh", &MeshOf);
  function("_reportJson", &ReportJson);
  function("_warnings", &WarningsOf);
  function("_timings", &TimingsOf);
  function("_exportMesh", &ExportMesh);
  function("_optionTable", &OptionTableOut);
  function("_runCommandLine", &RunCommandLine);
  function("_liveHeapBytes", &LiveHeapBytes);
}
