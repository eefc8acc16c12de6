#include "core/pipeline/cli.h"

#include <chrono>
#include <cstdio>

#include "core/io/mesh_writers.h"
#include "core/pipeline/pipeline.h"

namespace hex::pipeline {
namespace {

struct CliArgs {
  std::string input, output, report, dump_features, dump_field, dump_grid, sizing_path;
  Stage stage = Stage::kFinal;
  bool quiet = false, help = false;
  MeshOptions options;
};

/** Exit status for a failed stage: 2 for bad input or options, 1 for our own failures. */
int ExitCode(Status s) {
  return (s == Status::kInternal || s == Status::kCancelled) ? 1 : 2;
}

/** Splits "--name=value" and "--name value"; false with *error on a missing value. */
bool TakeValue(const std::vector<std::string>& args, std::size_t* i, std::string* name,
               std::string* value, std::string* error) {
  const std::string& a = args[*i];
  std::size_t eq = a.find('=');
  if (eq != std::string::npos) {
    *name = a.substr(2, eq - 2);
    *value = a.substr(eq + 1);
    return true;
  }
  *name = a.substr(2);
  if (*i + 1 >= args.size()) {
    *error = "option --" + *name + " needs a value";
    return false;
  }
  *value = args[++*i];
  return true;
}

/** True when `path` names a mesh format; otherwise sets the error ("<what>
 * must end in ..."). */
bool HasMeshExtension(const std::string& what, const std::string& path, std::string* error) {
  io::MeshFormat f;
  if (io::FormatFromPath(path, &f)) return true;
  *error = what + " must end in .vtk, .vtu, .mesh, .msh or .inp";
  return false;
}

/** Handles one "--flag [value]"; false with *error. */
bool ParseFlag(const std::vector<std::string>& args, std::size_t* i, CliArgs* c,
               std::string* error) {
  const std::string& a = args[*i];
  if (a == "--quiet") return c->quiet = true;
  if (a == "--help") return c->help = true;
  std::string name, value;
  if (!TakeValue(args, i, &name, &value, error)) return false;
  if (name == "stage") {
    // read and features produce no hex mesh to write (--dump-features has the features).
    if (!ParseStage(value, &c->stage) || c->stage < Stage::kGrid) {
      *error = "--stage must be one of grid, core, matched, final (got '" + value + "')";
      return false;
    }
    return true;
  }
  if (name == "report") return c->report = value, true;
  if (name == "dump-features") return c->dump_features = value, true;
  if (name == "dump-field") return c->dump_field = value, true;
  if (name == "dump-grid") {
    if (!HasMeshExtension("--dump-grid '" + value + "'", value, error)) return false;
    return c->dump_grid = value, true;
  }
  if (name == "sizing") return c->sizing_path = value, true;
  if (SetOption(c->options, name, value, error) != Status::kOk) return false;
  return true;
}

bool ParseArgs(const std::vector<std::string>& args, CliArgs* c, std::string* error) {
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "-h") {
      c->help = true;
    } else if (a == "-o") {
      if (i + 1 >= args.size()) return *error = "-o needs a file name", false;
      c->output = args[++i];
    } else if (a.rfind("--", 0) == 0) {
      if (!ParseFlag(args, &i, c, error)) return false;
    } else if (!a.empty() && a[0] == '-' && a.size() > 1) {
      return *error = "unknown option '" + a + "' (see --help)", false;
    } else if (c->input.empty()) {
      c->input = a;
    } else {
      return *error = "more than one input file ('" + c->input + "', '" + a + "')", false;
    }
  }
  if (c->help) return true;
  if (c->input.empty()) return *error = "no input STL file given (see --help)", false;
  if (c->output.empty()) return *error = "no output file given: use -o OUTPUT.vtk", false;
  return HasMeshExtension("output '" + c->output + "'", c->output, error);
}

double Seconds() {
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

/** Prints "hexmesh: <stage> done in X s" lines as stages finish. */
ProgressFn StderrProgress(const CliIo& io, bool quiet) {
  if (quiet) return nullptr;
  auto t0 = std::make_shared<double>(Seconds());
  return [&io, t0](Stage s, double f) {
    if (f == 0) *t0 = Seconds();
    if (f == 1) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "hexmesh: %-8s done in %.3f s\n", StageName(s),
                    Seconds() - *t0);
      io.err(buf);
    }
    return true;
  };
}

int Fail(const CliIo& io, int code, const std::string& message) {
  io.err("hexmesh: error: " + message + "\n");
  return code;
}

/** --dump-grid: the conforming adaptive grid (the grid stage's mesh). */
int WriteGridDump(const CliArgs& c, const Pipeline& p, const CliIo& io) {
  io::MeshFormat f;
  io::FormatFromPath(c.dump_grid, &f);
  std::string error;
  const HexMesh& g = p.MeshOf(Stage::kGrid);
  if (!io.write_file(c.dump_grid, io::WriteMesh(g, f), &error))
    return Fail(io, 1, "cannot write '" + c.dump_grid + "': " + error);
  if (!c.quiet)
    io.err("hexmesh: wrote " + c.dump_grid + " (conforming grid: " + std::to_string(g.HexCount()) +
           " hexes)\n");
  return 0;
}

/** Writes the requested outputs of a successful run; exit status. */
int WriteOutputs(const CliArgs& c, const Pipeline& p, const CliIo& io) {
  // A stage these options skip, or a withdrawn fitted mesh (warning final_invalid), falls
  // back to the stage before it that has a mesh (the pipeline's warnings say so).
  const Stage out = p.OutputStage(c.stage);
  io::MeshFormat f;
  io::FormatFromPath(c.output, &f);
  std::string error;
  const HexMesh& m = p.MeshOf(out);
  if (!io.write_file(c.output, io::WriteMesh(m, f), &error))
    return Fail(io, 1, "cannot write '" + c.output + "': " + error);
  if (!c.report.empty() && !io.write_file(c.report, p.ReportJson(), &error))
    return Fail(io, 1, "cannot write '" + c.report + "': " + error);
  if (!c.dump_features.empty() && !io.write_file(c.dump_features, p.FeaturesVtk(), &error))
    return Fail(io, 1, "cannot write '" + c.dump_features + "': " + error);
  if (!c.dump_field.empty() && !io.write_file(c.dump_field, p.FieldVtk(), &error))
    return Fail(io, 1, "cannot write '" + c.dump_field + "': " + error);
  if (!c.quiet) {
    io.err("hexmesh: wrote " + c.output + " (" + std::to_string(m.HexCount()) + " hexes, " +
           std::to_string(m.NodeCount()) + " nodes, stage '" + StageName(out) + "')\n");
  }
  return c.dump_grid.empty() ? 0 : WriteGridDump(c, p, io);
}

}  // namespace

std::string CliUsage() {
  std::string u =
      "usage: hexmesh INPUT.stl -o OUTPUT.{vtk,vtu,mesh,msh,inp} [options]\n\n"
      "Adaptive all-hexahedral mesh of the solid bounded by an STL surface.\n\noptions:\n"
      "  -o FILE                output mesh; the format follows the extension\n"
      "  --stage NAME           stop after grid|core|matched|final and write that\n"
      "                         stage's mesh (default final; stages this build lacks fall\n"
      "                         back to the last one it has, with a warning)\n"
      "  --report FILE.json     write the run report (see README)\n"
      "  --dump-features FILE.vtk  surfaces (SF), feature curves (CL), corners (CV)\n"
      "  --dump-field FILE.vtk  refinement source points and target levels\n"
      "  --dump-grid FILE.vtk   the conforming adaptive grid (the grid stage's mesh, with\n"
      "                         cell data level and template), whatever --stage is\n"
      "  --sizing FILE.json     sizing field (see README)\n"
      "  --quiet                no progress lines\n"
      "  --help                 this text\n";
  MeshOptions d;
  for (const OptionInfo& o : OptionTable()) {
    if (std::string(o.kind) == "json") continue;
    std::string flag = std::string("  --") + o.name + " X";
    flag.resize(25, ' ');
    u += flag + o.help + "\n";
  }
  u += "\nexit status: 0 success, 2 bad input or options, 1 internal failure\n";
  return u;
}

int RunCommandLine(const std::vector<std::string>& args, const CliIo& io) {
  CliArgs c;
  std::string error;
  if (!ParseArgs(args, &c, &error)) return Fail(io, 2, error);
  if (c.help) {
    io.out(CliUsage());
    return 0;
  }
  if (!c.sizing_path.empty()) {
    if (!io.read_file(c.sizing_path, &c.options.sizing, &error))
      return Fail(io, 2, "cannot read sizing file '" + c.sizing_path + "': " + error);
  }
  std::string bytes;
  if (!io.read_file(c.input, &bytes, &error))
    return Fail(io, 2, "cannot read '" + c.input + "': " + error);
  Pipeline p;
  if (p.SetOptions(c.options, &error) != Status::kOk) return Fail(io, 2, error);
  ProgressFn progress = StderrProgress(io, c.quiet);
  Status st =
      p.Load(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), c.input, progress);
  if (st == Status::kOk) st = p.RunTo(c.stage, progress);
  if (st != Status::kOk) return Fail(io, ExitCode(st), p.LastMessage());
  if (!c.quiet) {
    for (const Warning& w : p.Warnings()) io.err("hexmesh: warning: " + w.message + "\n");
  }
  return WriteOutputs(c, p, io);
}

}  // namespace hex::pipeline
