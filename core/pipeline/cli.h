// The hexmesh command line, as a function over an I/O interface, so the native CLI
// (tools/hexmesh_cli.cpp) and the WebAssembly CLI (tools/hexmesh.mjs) are the same code:
// same flags, outputs, report and exit codes by construction.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace hex::pipeline {

struct CliIo {
  /// Reads a whole file; false with *error set (e.g. "No such file or directory").
  std::function<bool(const std::string& path, std::string* bytes, std::string* error)> read_file;
  /// Writes a whole file; false with *error set.
  std::function<bool(const std::string& path, const std::string& data, std::string* error)>
      write_file;
  std::function<void(const std::string&)> err;  ///< standard error (progress, messages)
  std::function<void(const std::string&)> out;  ///< standard output (--help)
};

/// Runs `hexmesh INPUT.stl -o OUTPUT.{vtk,vtu,mesh,msh,inp} [options]` (args excludes the
/// program name). Exit status: 0 success, 2 bad input or options (message on err starting
/// "hexmesh: error:"), 1 internal failure. No output file is written on failure.
int RunCommandLine(const std::vector<std::string>& args, const CliIo& io);

/// The --help text.
std::string CliUsage();

}  // namespace hex::pipeline
