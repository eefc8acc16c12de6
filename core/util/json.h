// Minimal JSON text builder for reports (no parsing here). Numbers are written with
// 17 significant digits so that the report round-trips doubles exactly; non-finite
// numbers become null.
#pragma once

#include <cstdint>
#include <string>

namespace hex::util {

/// Appends `s` as a JSON string literal (quoted, escaped) to *out.
void AppendJsonString(const std::string& s, std::string* out);
/// Appends a double as a JSON number (shortest of %.17g), or null when not finite.
void AppendJsonNumber(double v, std::string* out);

/// Streaming writer: handles commas and nesting. Keys are only valid inside objects.
class JsonWriter {
 public:
  JsonWriter& BeginObject();
  JsonWriter& EndObject();
  JsonWriter& BeginArray();
  JsonWriter& EndArray();
  JsonWriter& Key(const std::string& k);
  JsonWriter& String(const std::string& v);
  JsonWriter& Number(double v);
  JsonWriter& Int(long long v);
  JsonWriter& Bool(bool v);
  JsonWriter& Null();
  /// Inserts pre-formatted JSON text as one value.
  JsonWriter& Raw(const std::string& json);
  const std::string& str() const { return out_; }

 private:
  void Separate();
  std::string out_;
  std::string first_;  ///< one char per open container: '1' while nothing written yet
  bool after_key_ = false;
};

}  // namespace hex::util
