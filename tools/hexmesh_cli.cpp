// Native command-line front end: real files and stdio around pipeline::RunCommandLine.
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/pipeline/cli.h"

namespace {

/** Reads a whole file into *bytes. */
bool ReadFile(const std::string& path, std::string* bytes, std::string* error) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return *error = std::strerror(errno), false;
  bytes->clear();
  char buf[1 << 16];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) bytes->append(buf, n);
  bool ok = !std::ferror(f);
  if (!ok) *error = std::strerror(errno);
  std::fclose(f);
  return ok;
}

/** Writes the file via a temporary name, so a failed write leaves no partial output. */
bool WriteFile(const std::string& path, const std::string& data, std::string* error) {
  std::string tmp = path + ".part";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return *error = std::strerror(errno), false;
  bool ok = std::fwrite(data.data(), 1, data.size(), f) == data.size();
  ok = (std::fclose(f) == 0) && ok;
  if (ok && std::rename(tmp.c_str(), path.c_str()) != 0) ok = false;
  if (!ok) {
    *error = std::strerror(errno);
    std::remove(tmp.c_str());
  }
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  hex::pipeline::CliIo io;
  io.read_file = ReadFile;
  io.write_file = WriteFile;
  io.err = [](const std::string& s) { std::fputs(s.c_str(), stderr); };
  io.out = [](const std::string& s) { std::fputs(s.c_str(), stdout); };
  return hex::pipeline::RunCommandLine(args, io);
}
