// Test helper: what a test does when an outside tool it needs (VTK's Python bindings,
// meshio, the judge, the shared corpus) is missing. Outside CI it skips, saying what is
// missing; in CI (the environment variable CI set to anything but "", "0" or "false") it
// fails, because tools/bootstrap installs every one of them there.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

namespace hex::testing {

/** True when the environment variable CI is set to anything but "", "0" or "false". */
inline bool InCi() {
  const char* ci = std::getenv("CI");
  if (ci == nullptr) return false;
  const std::string v = ci;
  return !v.empty() && v != "0" && v != "false";
}

}  // namespace hex::testing

/// In a TEST body: skips (outside CI) or fails (in CI) with `message`, and returns.
#define HEX_REQUIRE_TOOL_OR_SKIP(message)                                                 \
  do {                                                                                    \
    if (::hex::testing::InCi()) {                                                         \
      FAIL() << "required in CI (tools/bootstrap installs it): " << message;              \
    } else {                                                                              \
      GTEST_SKIP() << message << " (skipped: CI is not set; in CI this fails)";           \
    }                                                                                     \
  } while (0)
