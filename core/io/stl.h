// STL input: binary and ASCII, from memory or from a path.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/types.h"

namespace hex::io {

struct StlReadOptions {
  std::size_t max_triangles = 20'000'000;  ///< more than this -> Status::kTooLarge
};

struct StlReadResult {
  Status status = Status::kOk;
  std::string message;          ///< on failure: reason with byte offset or line number
  TriangleSoup soup;
  std::vector<Warning> warnings;
};

/// Parses an STL file held in memory.
///
/// Binary vs ASCII is decided by content: binary when n >= 84 and n == 84 + 50 * count for
/// the little-endian count at byte 80 (even if the header begins with "solid"); otherwise
/// the bytes must be ASCII STL (optional UTF-8 BOM, CRLF or LF, tabs, several `solid`
/// blocks, exponents, keywords in any case). Errors (status, message):
///  - kEmptyInput: zero bytes;
///  - kInvalidStl: truncated binary / count-size mismatch (message gives both counts),
///    malformed text (message gives the line), NaN/Inf coordinate (names the triangle),
///    not an STL at all, no triangles;
///  - kTooLarge: more than options.max_triangles triangles.
/// Facet normals in the file are ignored (orientation comes from vertex order).
///
/// Details: triangle indices in messages are 0-based; ASCII numbers are converted with
/// strtof on a copied token (one rounding to float32, the same natively and in WASM;
/// assumes the "C" locale); "facet" without "normal", a missing final "endsolid" and NUL
/// padding at the end are accepted. Warnings (codes): "binary_solid_header" (binary file
/// whose header starts with "solid"), "missing_endsolid". A damaged binary file whose
/// header starts with "solid" is reported as a binary size mismatch. Memory is bounded by
/// the input size: the binary count is checked against the byte length (and the limit)
/// before anything is allocated. std::bad_alloc becomes kInternal.
StlReadResult ReadStl(const uint8_t* bytes, std::size_t n, const StlReadOptions& options = {});

/// Reads the whole file at `path` and parses it with ReadStl. A missing or unreadable file
/// gives kInvalidStl with the path and the OS reason in the message.
StlReadResult ReadStlFile(const std::string& path, const StlReadOptions& options = {});

}  // namespace hex::io
