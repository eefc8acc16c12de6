// The --sizing JSON file: a small strict JSON reader (RFC 8259 subset: no
// comments, nesting depth <= 64) and the sizing schema documented in field.h.
#include <cmath>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "core/field/field.h"

namespace hex::field {
namespace {

struct JValue {
  enum Kind { kNull, kBool, kNumber, kString, kArray, kObject } kind = kNull;
  double number = 0;
  bool boolean = false;
  std::string text;
  std::vector<JValue> items;
  std::vector<std::pair<std::string, JValue>> members;
  std::vector<std::size_t> member_pos;  ///< byte offset of each member's key
  std::size_t pos = 0;                  ///< byte offset where the value starts
};

/** "at byte N (line L, column C)" for offset `pos` of `text`. */
std::string Where(const std::string& text, std::size_t pos) {
  std::size_t line = 1, col = 1;
  for (std::size_t i = 0; i < pos && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  return "at byte " + std::to_string(pos) + " (line " + std::to_string(line) +
         ", column " + std::to_string(col) + ")";
}

/** Recursive-descent JSON parser; the first error wins and stops it. */
class Parser {
 public:
  explicit Parser(const std::string& text) : t_(text) {}
  bool Parse(JValue* out) {
    SkipSpace();
    if (!Value(out, 0)) return false;
    SkipSpace();
    if (i_ != t_.size()) return Fail("unexpected text after the JSON value");
    return true;
  }
  const std::string& Error() const { return error_; }

 private:
  bool Fail(const std::string& what) {
    if (error_.empty()) error_ = "sizing: " + what + " " + Where(t_, i_);
    return false;
  }
  void SkipSpace() {
    while (i_ < t_.size() && (t_[i_] == ' ' || t_[i_] == '\t' ||
                              t_[i_] == '\n' || t_[i_] == '\r'))
      ++i_;
  }
  bool Literal(const char* word) {
    std::size_t n = std::char_traits<char>::length(word);
    if (t_.compare(i_, n, word) != 0) return Fail("invalid literal");
    i_ += n;
    return true;
  }
  bool Value(JValue* v, int depth) {
    if (depth > 64) return Fail("nesting deeper than 64");
    if (i_ >= t_.size()) return Fail("unexpected end of text");
    v->pos = i_;
    char c = t_[i_];
    if (c == '{') return Object(v, depth);
    if (c == '[') return Array(v, depth);
    if (c == '"') {
      v->kind = JValue::kString;
      return String(&v->text);
    }
    if (c == 't' || c == 'f') {
      v->kind = JValue::kBool;
      v->boolean = c == 't';
      return Literal(c == 't' ? "true" : "false");
    }
    if (c == 'n') return Literal("null");
    if (c == '-' || (c >= '0' && c <= '9')) return Number(v);
    return Fail(std::string("unexpected character '") + c + "'");
  }
  bool Digits() {
    std::size_t start = i_;
    while (i_ < t_.size() && t_[i_] >= '0' && t_[i_] <= '9') ++i_;
    return i_ > start;
  }
  bool Number(JValue* v) {
    std::size_t start = i_;
    if (t_[i_] == '-') ++i_;
    bool zero = i_ < t_.size() && t_[i_] == '0';
    std::size_t int_start = i_;
    if (!Digits() || (zero && i_ - int_start > 1))
      return Fail("invalid number");
    if (i_ < t_.size() && t_[i_] == '.') {
      ++i_;
      if (!Digits()) return Fail("invalid number");
    }
    if (i_ < t_.size() && (t_[i_] == 'e' || t_[i_] == 'E')) {
      ++i_;
      if (i_ < t_.size() && (t_[i_] == '+' || t_[i_] == '-')) ++i_;
      if (!Digits()) return Fail("invalid number");
    }
    v->kind = JValue::kNumber;
    v->number = std::strtod(t_.substr(start, i_ - start).c_str(), nullptr);
    if (!std::isfinite(v->number)) {
      i_ = start;
      return Fail("number out of range");
    }
    return true;
  }
  bool String(std::string* out) {
    ++i_;  // opening quote
    while (i_ < t_.size() && t_[i_] != '"') {
      unsigned char c = static_cast<unsigned char>(t_[i_]);
      if (c < 0x20) return Fail("control character in string");
      if (c != '\\') {
        out->push_back(static_cast<char>(c));
        ++i_;
        continue;
      }
      if (++i_ >= t_.size()) break;
      char e = t_[i_++];
      static const std::string kFrom = "\"\\/bfnrt", kTo = "\"\\/\b\f\n\r\t";
      std::size_t k = kFrom.find(e);
      if (k != std::string::npos) {
        out->push_back(kTo[k]);
      } else if (e == 'u' && i_ + 4 <= t_.size() &&
                 t_.find_first_not_of("0123456789abcdefABCDEF", i_) >= i_ + 4) {
        out->push_back('?');  // ids and keys are ASCII; the code point itself
                              // is not needed
        i_ += 4;
      } else {
        --i_;
        return Fail("invalid escape in string");
      }
    }
    if (i_ >= t_.size()) return Fail("unterminated string");
    ++i_;
    return true;
  }
  bool Array(JValue* v, int depth) {
    v->kind = JValue::kArray;
    ++i_;
    SkipSpace();
    if (i_ < t_.size() && t_[i_] == ']') return ++i_, true;
    while (true) {
      v->items.emplace_back();
      SkipSpace();
      if (!Value(&v->items.back(), depth + 1)) return false;
      SkipSpace();
      if (i_ < t_.size() && t_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < t_.size() && t_[i_] == ']') return ++i_, true;
      return Fail("expected ',' or ']'");
    }
  }
  bool Object(JValue* v, int depth) {
    v->kind = JValue::kObject;
    ++i_;
    SkipSpace();
    if (i_ < t_.size() && t_[i_] == '}') return ++i_, true;
    while (true) {
      SkipSpace();
      if (i_ >= t_.size() || t_[i_] != '"')
        return Fail("expected a key string");
      v->member_pos.push_back(i_);
      v->members.emplace_back();
      if (!String(&v->members.back().first)) return false;
      SkipSpace();
      if (i_ >= t_.size() || t_[i_] != ':') return Fail("expected ':'");
      ++i_;
      SkipSpace();
      if (!Value(&v->members.back().second, depth + 1)) return false;
      SkipSpace();
      if (i_ < t_.size() && t_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < t_.size() && t_[i_] == '}') return ++i_, true;
      return Fail("expected ',' or '}'");
    }
  }
  const std::string& t_;
  std::size_t i_ = 0;
  std::string error_;
};

/** Schema checks over a parsed document; the first error wins. */
class SizingReader {
 public:
  explicit SizingReader(const std::string& text) : t_(text) {}
  bool Read(const JValue& root, SizingSpec* out) {
    if (root.kind != JValue::kObject)
      return Fail("the top level must be an object", root.pos);
    for (std::size_t m = 0; m < root.members.size(); ++m) {
      const auto& [key, value] = root.members[m];
      bool ok = true;
      if (key == "global") {
        ok = Size(value, &out->global);
      } else if (key == "surfaces" || key == "curves") {
        ok = Entries(value, key == "surfaces" ? &out->surfaces : &out->curves);
      } else if (key == "boxes") {
        ok = Boxes(value, &out->boxes);
      } else {
        ok = Fail("unknown key \"" + key +
                      "\" (expected global, surfaces, curves, boxes)",
                  root.member_pos[m]);
      }
      if (!ok) return false;
    }
    return true;
  }
  const std::string& Error() const { return error_; }

 private:
  bool Fail(const std::string& what, std::size_t pos) {
    error_ = "sizing: " + what + " " + Where(t_, pos);
    return false;
  }
  bool Size(const JValue& v, double* out) {
    if (v.kind != JValue::kNumber || !(v.number > 0))
      return Fail("a size must be a number > 0", v.pos);
    *out = v.number;
    return true;
  }
  const JValue* Member(const JValue& obj, const std::string& key) {
    for (std::size_t m = 0; m < obj.members.size(); ++m)
      if (obj.members[m].first == key) return &obj.members[m].second;
    Fail("missing key \"" + key + "\"", obj.pos);
    return nullptr;
  }
  bool OnlyKeys(const JValue& obj, const std::vector<std::string>& keys) {
    for (std::size_t m = 0; m < obj.members.size(); ++m) {
      bool known = false;
      for (const std::string& k : keys)
        known = known || obj.members[m].first == k;
      if (!known)
        return Fail("unknown key \"" + obj.members[m].first + "\"",
                    obj.member_pos[m]);
    }
    return true;
  }
  bool Entries(const JValue& v, std::vector<SizingEntry>* out) {
    if (v.kind != JValue::kArray)
      return Fail("expected an array of {\"id\", \"size\"}", v.pos);
    for (const JValue& e : v.items) {
      if (e.kind != JValue::kObject)
        return Fail("expected an object {\"id\", \"size\"}", e.pos);
      if (!OnlyKeys(e, {"id", "size"})) return false;
      const JValue* id = Member(e, "id");
      const JValue* size = Member(e, "size");
      if (!id || !size) return false;
      if (id->kind != JValue::kNumber || id->number < 0 ||
          id->number > 4294967295.0 || id->number != std::floor(id->number))
        return Fail("an id must be an integer >= 0", id->pos);
      SizingEntry entry;
      entry.id = static_cast<uint32_t>(id->number);
      if (!Size(*size, &entry.size)) return false;
      out->push_back(entry);
    }
    return true;
  }
  bool Point(const JValue& v, std::array<double, 3>* out) {
    if (v.kind != JValue::kArray || v.items.size() != 3)
      return Fail("expected [x, y, z]", v.pos);
    for (int a = 0; a < 3; ++a) {
      if (v.items[a].kind != JValue::kNumber)
        return Fail("expected a number", v.items[a].pos);
      (*out)[a] = v.items[a].number;
    }
    return true;
  }
  bool Boxes(const JValue& v, std::vector<SizingBox>* out) {
    if (v.kind != JValue::kArray)
      return Fail("expected an array of boxes", v.pos);
    for (const JValue& e : v.items) {
      if (e.kind != JValue::kObject)
        return Fail("expected {\"min\", \"max\", \"size\"}", e.pos);
      if (!OnlyKeys(e, {"min", "max", "size"})) return false;
      const JValue* mn = Member(e, "min");
      const JValue* mx = mn ? Member(e, "max") : nullptr;
      const JValue* size = mx ? Member(e, "size") : nullptr;
      if (!size) return false;
      SizingBox b;
      if (!Point(*mn, &b.box.min) || !Point(*mx, &b.box.max) ||
          !Size(*size, &b.size))
        return false;
      for (int a = 0; a < 3; ++a)
        if (b.box.min[a] > b.box.max[a]) return Fail("box min > max", mn->pos);
      out->push_back(b);
    }
    return true;
  }
  const std::string& t_;
  std::string error_;
};

}  // namespace

Status ParseSizing(const std::string& json, SizingSpec* out,
                   std::string* message) {
  *out = SizingSpec{};
  if (json.find_first_not_of(" \t\r\n") == std::string::npos)
    return Status::kOk;
  JValue root;
  Parser parser(json);
  if (!parser.Parse(&root)) {
    if (message) *message = parser.Error();
    return Status::kInvalidOption;
  }
  SizingReader reader(json);
  if (!reader.Read(root, out)) {
    if (message) *message = reader.Error();
    *out = SizingSpec{};
    return Status::kInvalidOption;
  }
  return Status::kOk;
}

}  // namespace hex::field
