// STL reader: binary (80-byte header, uint32 count, 50 bytes per facet) and
// ASCII
// ("solid ... facet normal ... outer loop vertex x y z ... endloop endfacet ...
// endsolid"). Format facts: https://en.wikipedia.org/wiki/STL_(file_format).
// The binary/ASCII decision follows the size test first (a binary file whose
// header begins with "solid" is common).
#include "core/io/stl.h"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

namespace hex::io {
namespace {

constexpr std::size_t kHeaderBytes = 84;
constexpr std::size_t kFacetBytes = 50;
/// Longest numeric token we accept in ASCII files (longer ones are malformed).
constexpr std::size_t kMaxNumberChars = 63;

/** One place to build failures so every error path sets status and message
 * together. */
StlReadResult Fail(Status status, std::string message) {
  StlReadResult r;
  r.status = status;
  r.message = std::move(message);
  return r;
}

/** Endian-independent little-endian load (the count field of a binary file). */
uint32_t LoadU32Le(const uint8_t* p) {
  return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) |
         (uint32_t{p[3]} << 24);
}

/** Float32 whose exponent bits are all ones is NaN or +-Inf. */
bool IsFiniteBits(float f) {
  uint32_t bits;
  std::memcpy(&bits, &f, 4);
  return (bits & 0x7f800000u) != 0x7f800000u;
}

/** Non-zero when one of the 9 floats at p is NaN or +-Inf (branch-free). */
uint32_t NonFiniteMask(const float* p) {
  uint32_t bits[9];
  std::memcpy(bits, p, sizeof bits);
  uint32_t mask = 0;
  for (uint32_t b : bits) mask |= ((b & 0x7f800000u) == 0x7f800000u) ? 1u : 0u;
  return mask;
}

/** Copies 9 little-endian float32 corners of one facet (skipping its normal).
 */
void LoadCorners(const uint8_t* facet, float* out) {
  if constexpr (std::endian::native == std::endian::little) {
    std::memcpy(out, facet + 12, 36);
  } else {
    for (int i = 0; i < 9; ++i) {
      uint32_t bits = LoadU32Le(facet + 12 + 4 * i);
      std::memcpy(out + i, &bits, 4);
    }
  }
}

std::string TooLargeMessage(uint64_t count, std::size_t limit) {
  return "STL has " + std::to_string(count) +
         " triangles, more than the limit of " + std::to_string(limit) +
         " (option --max-triangles)";
}

std::string NonFiniteMessage(std::size_t triangle, int vertex) {
  return "non-finite coordinate (NaN or Inf) in triangle " +
         std::to_string(triangle) + " (vertex " + std::to_string(vertex) +
         "; both 0-based)";
}

/** Index of the first facet with a NaN/Inf corner coordinate, or count if none.
 */
std::size_t FirstNonFinite(const std::vector<float>& corners, int* vertex) {
  const std::size_t n = corners.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (!IsFiniteBits(corners[i])) {
      *vertex = static_cast<int>((i % 9) / 3);
      return i / 9;
    }
  }
  return n / 9;
}

StlReadResult ReadBinary(const uint8_t* bytes, std::size_t count,
                         const StlReadOptions& options) {
  if (count > options.max_triangles) {
    return Fail(Status::kTooLarge,
                TooLargeMessage(count, options.max_triangles));
  }
  if (count == 0)
    return Fail(Status::kInvalidStl, "no triangles (binary STL with count 0)");
  StlReadResult r;
  r.soup.ascii = false;
  r.soup.corners.resize(count * 9);
  float* out = r.soup.corners.data();
  const uint8_t* facet = bytes + kHeaderBytes;
  uint32_t non_finite = 0;  // checked while the facet is still in cache
  for (std::size_t t = 0; t < count; ++t, facet += kFacetBytes, out += 9) {
    LoadCorners(facet, out);
    non_finite |= NonFiniteMask(out);
  }
  if (non_finite != 0) {
    int vertex = 0;
    const std::size_t bad = FirstNonFinite(r.soup.corners, &vertex);
    return Fail(Status::kInvalidStl,
                NonFiniteMessage(bad, vertex) + ", at byte offset " +
                    std::to_string(kHeaderBytes + kFacetBytes * bad + 12 +
                                   12 * vertex));
  }
  return r;
}

// ---------------------------------------------------------------------------------------
// ASCII

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' ||
         c == '\v';
}

char LowerAscii(char c) {
  return (c >= 'A' && c <= 'Z') ? static_cast<char>(c + 32) : c;
}

/** Case-insensitive comparison of [p, p+len) with a lower-case keyword. */
bool EqualsKeyword(const char* p, std::size_t len, const char* keyword) {
  const std::size_t klen = std::strlen(keyword);
  if (len != klen) return false;
  for (std::size_t i = 0; i < len; ++i) {
    if (LowerAscii(p[i]) != keyword[i]) return false;
  }
  return true;
}

/** Byte offset after an optional UTF-8 byte-order mark. */
std::size_t SkipBom(const uint8_t* bytes, std::size_t n) {
  return (n >= 3 && bytes[0] == 0xEF && bytes[1] == 0xBB && bytes[2] == 0xBF)
             ? 3
             : 0;
}

/** True when the bytes start (after BOM and whitespace) with "solid", any case.
 */
bool LooksLikeAscii(const uint8_t* bytes, std::size_t n) {
  std::size_t i = SkipBom(bytes, n);
  while (i < n && IsSpace(static_cast<char>(bytes[i]))) ++i;
  if (n - i < 5) return false;
  const char* p = reinterpret_cast<const char*>(bytes + i);
  for (int k = 0; k < 5; ++k) {
    if (LowerAscii(p[k]) != "solid"[k]) return false;
  }
  return true;
}

/** True when the bytes contain control characters that never occur in text STL.
 */
bool HasBinaryBytes(const uint8_t* bytes, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    const uint8_t c = bytes[i];
    if (c < 0x20 && !IsSpace(static_cast<char>(c))) return true;
  }
  return false;
}

/** Whitespace-separated tokens with line tracking (LF, CRLF and lone CR all end
 * a line). */
class Tokenizer {
 public:
  Tokenizer(const char* begin, const char* end) : p_(begin), end_(end) {}

  /// Advances to the next token; false at end of input.
  bool Next() {
    SkipSpace();
    tok_ = p_;
    tok_line_ = line_;
    while (p_ < end_ && !IsSpace(*p_)) ++p_;
    tok_len_ = static_cast<std::size_t>(p_ - tok_);
    return tok_len_ > 0;
  }
  /// Skips the rest of the current line (solid / endsolid names).
  void SkipLine() {
    while (p_ < end_ && *p_ != '\n' && *p_ != '\r') ++p_;
  }
  /// True when only whitespace and NUL padding remain.
  bool AtEndIgnoringPadding() {
    SkipSpace();
    const char* q = p_;
    while (q < end_ && *q == '\0') ++q;
    return q == end_;
  }
  bool Is(const char* keyword) const {
    return EqualsKeyword(tok_, tok_len_, keyword);
  }
  std::string Token() const {
    const std::size_t shown = tok_len_ > 40 ? 40 : tok_len_;
    std::string s(tok_, shown);
    for (char& c : s) {
      if (static_cast<unsigned char>(c) < 0x20 ||
          static_cast<unsigned char>(c) >= 0x7f)
        c = '?';
    }
    return tok_len_ == 0 ? std::string("end of file")
                         : "'" + s + (shown < tok_len_ ? "...'" : "'");
  }
  std::size_t Line() const { return tok_line_; }
  const char* Data() const { return tok_; }
  std::size_t Length() const { return tok_len_; }

 private:
  void SkipSpace() {
    while (p_ < end_ && IsSpace(*p_)) {
      if (*p_ == '\n') {
        ++line_;
      } else if (*p_ == '\r' && (p_ + 1 == end_ || p_[1] != '\n')) {
        ++line_;
      }
      ++p_;
    }
  }

  const char* p_;
  const char* end_;
  const char* tok_ = nullptr;
  std::size_t tok_len_ = 0;
  std::size_t line_ = 1;
  std::size_t tok_line_ = 1;
};

/** ASCII parse state shared by the grammar helpers; `error` is set on the first
 * failure. */
struct AsciiParser {
  AsciiParser(const char* begin, const char* end, const StlReadOptions& opts,
              std::vector<float>& out)
      : tz(begin, end), options(opts), corners(out) {}

  Tokenizer tz;
  const StlReadOptions& options;
  std::vector<float>& corners;
  Status status = Status::kOk;
  std::string error;
  bool saw_endsolid_eof = false;

  bool Error(Status s, std::string message) {
    if (status == Status::kOk) {
      status = s;
      error = std::move(message);
    }
    return false;
  }
  bool Expected(const char* what) {
    return Error(Status::kInvalidStl, "line " + std::to_string(tz.Line()) +
                                          ": expected " + what + ", found " +
                                          tz.Token());
  }
  /// Reads the next token and checks it is the keyword.
  bool Expect(const char* keyword) {
    tz.Next();
    if (tz.Is(keyword)) return true;
    std::string quoted(1, '\'');
    quoted.append(keyword).push_back('\'');
    return Expected(quoted.c_str());
  }
  /// Reads the next token as a float (strtof on a NUL-terminated copy:
  /// identical results natively and in WebAssembly, and one rounding straight
  /// to float32).
  bool Number(float* out) {
    tz.Next();
    const std::size_t len = tz.Length();
    if (len == 0 || len > kMaxNumberChars) return Expected("a number");
    char buf[kMaxNumberChars + 1];
    std::memcpy(buf, tz.Data(), len);
    buf[len] = '\0';
    char* end = nullptr;
    *out = std::strtof(buf, &end);
    if (end != buf + len) return Expected("a number");
    return true;
  }
  bool Facet();
  bool Loop(std::size_t facet_line);
  bool Solid();
  bool File();
};

/** "outer loop" already consumed: exactly three vertices, then "endloop". */
bool AsciiParser::Loop(std::size_t facet_line) {
  const std::size_t triangle = corners.size() / 9;
  for (int v = 0;; ++v) {
    tz.Next();
    if (tz.Is("endloop")) {
      if (v == 3) return true;
      return Error(Status::kInvalidStl, "line " + std::to_string(tz.Line()) +
                                            ": facet starting at line " +
                                            std::to_string(facet_line) +
                                            " has " + std::to_string(v) +
                                            " vertices, expected 3");
    }
    if (!tz.Is("vertex")) return Expected(v < 3 ? "'vertex'" : "'endloop'");
    if (v == 3) {
      return Error(Status::kInvalidStl, "line " + std::to_string(tz.Line()) +
                                            ": facet starting at line " +
                                            std::to_string(facet_line) +
                                            " has more than 3 vertices");
    }
    const std::size_t line = tz.Line();
    float xyz[3];
    for (float& c : xyz) {
      if (!Number(&c)) return false;
    }
    for (float c : xyz) {
      if (!IsFiniteBits(c)) {
        return Error(Status::kInvalidStl, "line " + std::to_string(line) +
                                              ": " +
                                              NonFiniteMessage(triangle, v));
      }
    }
    corners.insert(corners.end(), xyz, xyz + 3);
  }
}

/** "facet" already consumed: optional "normal n n n", then the loop and
 * "endfacet". */
bool AsciiParser::Facet() {
  const std::size_t facet_line = tz.Line();
  if (corners.size() / 9 >= options.max_triangles) {
    return Error(
        Status::kTooLarge,
        "line " + std::to_string(facet_line) + ": " +
            TooLargeMessage(corners.size() / 9 + 1, options.max_triangles) +
            " (counting stopped here)");
  }
  tz.Next();
  if (tz.Is("normal")) {
    float normal;  // ignored: orientation comes from vertex order
    for (int i = 0; i < 3; ++i) {
      if (!Number(&normal)) return false;
    }
    tz.Next();
  }
  if (!tz.Is("outer")) return Expected("'outer'");
  if (!Expect("loop")) return false;
  if (!Loop(facet_line)) return false;
  return Expect("endfacet");
}

/** "solid" already seen at the current token: name, facets, "endsolid". */
bool AsciiParser::Solid() {
  tz.SkipLine();  // the solid's name
  while (true) {
    if (!tz.Next()) {
      saw_endsolid_eof = true;  // tolerated: a missing final "endsolid"
      return true;
    }
    if (tz.Is("endsolid")) {
      tz.SkipLine();
      return true;
    }
    if (!tz.Is("facet")) return Expected("'facet' or 'endsolid'");
    if (!Facet()) return false;
  }
}

/** One or more solid blocks, then only whitespace / NUL padding. */
bool AsciiParser::File() {
  tz.Next();
  if (tz.Length() < 5 || !EqualsKeyword(tz.Data(), 5, "solid"))
    return Expected("'solid'");
  while (true) {
    if (!Solid()) return false;
    if (saw_endsolid_eof || tz.AtEndIgnoringPadding()) return true;
    tz.Next();
    if (tz.Length() < 5 || !EqualsKeyword(tz.Data(), 5, "solid")) {
      return Expected("'solid' or end of file");
    }
  }
}

StlReadResult ReadAscii(const uint8_t* bytes, std::size_t n,
                        const StlReadOptions& options) {
  StlReadResult r;
  r.soup.ascii = true;
  // A facet takes at least ~100 bytes of text; reserve from that, bounded by
  // the input.
  r.soup.corners.reserve(std::min(n / 128 + 1, options.max_triangles) * 9);
  const std::size_t start = SkipBom(bytes, n);
  const char* text = reinterpret_cast<const char*>(bytes);
  AsciiParser parser(text + start, text + n, options, r.soup.corners);
  if (!parser.File()) return Fail(parser.status, "ASCII STL: " + parser.error);
  if (r.soup.corners.empty()) {
    return Fail(Status::kInvalidStl, "no triangles (ASCII STL with no facets)");
  }
  if (parser.saw_endsolid_eof) {
    r.warnings.push_back(
        {"missing_endsolid", "ASCII STL ends without 'endsolid'"});
  }
  r.soup.corners.shrink_to_fit();
  return r;
}

// ---------------------------------------------------------------------------------------

std::string SizeMismatchMessage(uint32_t count, std::size_t n) {
  const uint64_t expected = kHeaderBytes + uint64_t{kFacetBytes} * count;
  const uint64_t room = (n - kHeaderBytes) / kFacetBytes;
  std::string m = "binary STL size mismatch: header says " +
                  std::to_string(count) + " triangles (" +
                  std::to_string(expected) + " bytes expected), file has " +
                  std::to_string(n) + " bytes (room for " +
                  std::to_string(room) + " triangles";
  const uint64_t extra = (n - kHeaderBytes) % kFacetBytes;
  if (extra != 0) m += " and " + std::to_string(extra) + " extra bytes";
  return m + ")";
}

/** Name of a common non-STL format recognised by its signature, or "". */
std::string KnownFormat(const uint8_t* bytes, std::size_t n) {
  struct Signature {
    const char* magic;
    std::size_t len;
    const char* name;
  };
  static const Signature kSignatures[] = {
      {"\x89PNG\r\n\x1a\n", 8, "a PNG image"},
      {"\xFF\xD8\xFF", 3, "a JPEG image"},
      {"PK\x03\x04", 4, "a ZIP archive (3MF?)"},
      {"%PDF", 4, "a PDF document"},
      {"\x1f\x8b", 2, "a gzip file"},
      {"GIF8", 4, "a GIF image"}};
  for (const Signature& s : kSignatures) {
    if (n >= s.len && std::memcmp(bytes, s.magic, s.len) == 0) return s.name;
  }
  return "";
}

/** Size and first bytes, for "not an STL file" messages. */
std::string DescribeBytes(const uint8_t* bytes, std::size_t n) {
  static const char kHex[] = "0123456789abcdef";
  std::string hex;
  for (std::size_t i = 0; i < n && i < 8; ++i) {
    if (i) hex += ' ';
    hex += kHex[bytes[i] >> 4];
    hex += kHex[bytes[i] & 15];
  }
  return std::to_string(n) + " bytes, first bytes " + hex;
}

StlReadResult Dispatch(const uint8_t* bytes, std::size_t n,
                       const StlReadOptions& options) {
  if (n == 0 || bytes == nullptr)
    return Fail(Status::kEmptyInput, "empty file (0 bytes)");
  uint32_t count = 0;
  if (n >= kHeaderBytes) {
    count = LoadU32Le(bytes + 80);
    if (n == kHeaderBytes + uint64_t{kFacetBytes} * count) {
      StlReadResult r = ReadBinary(bytes, count, options);
      if (r.status == Status::kOk && LooksLikeAscii(bytes, n)) {
        r.warnings.push_back(
            {"binary_solid_header",
             "binary STL whose header begins with 'solid' (read as binary: "
             "the size matches the triangle count)"});
      }
      return r;
    }
  }
  if (LooksLikeAscii(bytes, n)) {
    StlReadResult r = ReadAscii(bytes, n, options);
    // A damaged binary file whose header happens to begin with "solid".
    if (r.status == Status::kInvalidStl && n >= kHeaderBytes &&
        HasBinaryBytes(bytes, n)) {
      return Fail(Status::kInvalidStl,
                  SizeMismatchMessage(count, n) +
                      "; the header begins with 'solid' but the "
                      "content is not ASCII STL");
    }
    return r;
  }
  const std::string kind = KnownFormat(bytes, n);
  if (!kind.empty()) {
    return Fail(Status::kInvalidStl, "not an STL file: looks like " + kind +
                                         " (" + DescribeBytes(bytes, n) + ")");
  }
  if (n >= kHeaderBytes) {
    return Fail(Status::kInvalidStl, SizeMismatchMessage(count, n));
  }
  return Fail(Status::kInvalidStl,
              "not an STL file: too short for binary STL (84 bytes minimum) "
              "and does not begin with 'solid' (" +
                  DescribeBytes(bytes, n) + ")");
}

/** Reads an open stream to its end (growing geometrically; works for pipes as
 * well). */
void ReadAll(std::FILE* f, std::vector<uint8_t>* data) {
  std::size_t used = 0;
  while (true) {
    if (data->size() - used < (1u << 16))
      data->resize(std::max(2 * data->size(), used + (1u << 16)));
    const std::size_t got =
        std::fread(data->data() + used, 1, data->size() - used, f);
    used += got;
    if (got == 0) break;
  }
  data->resize(used);
}

}  // namespace

StlReadResult ReadStl(const uint8_t* bytes, std::size_t n,
                      const StlReadOptions& options) {
  try {
    return Dispatch(bytes, n, options);
  } catch (const std::bad_alloc&) {
    return Fail(Status::kInternal, "out of memory while reading a " +
                                       std::to_string(n) + "-byte STL");
  }
}

StlReadResult ReadStlFile(const std::string& path,
                          const StlReadOptions& options) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    const int err = errno;
    return Fail(Status::kInvalidStl,
                "cannot open '" + path + "': " + std::strerror(err));
  }
  std::vector<uint8_t> data;
  try {
    ReadAll(f, &data);
  } catch (const std::bad_alloc&) {
    std::fclose(f);
    return Fail(Status::kInternal,
                "out of memory while reading '" + path + "'");
  }
  const bool failed = std::ferror(f) != 0;
  const int err = errno;
  std::fclose(f);
  if (failed) {
    return Fail(Status::kInvalidStl,
                "cannot read '" + path + "': " + std::strerror(err));
  }
  StlReadResult r = ReadStl(data.data(), data.size(), options);
  if (r.status != Status::kOk) r.message = path + ": " + r.message;
  return r;
}

}  // namespace hex::io
