#include "core/types.h"

namespace hex {

const char* StatusName(Status s) {
  switch (s) {
    case Status::kOk: return "ok";
    case Status::kEmptyInput: return "empty_input";
    case Status::kInvalidStl: return "invalid_stl";
    case Status::kTooLarge: return "too_large";
    case Status::kInvalidOption: return "invalid_option";
    case Status::kNotImplemented: return "not_implemented";
    case Status::kTooManyCells: return "too_many_cells";
    case Status::kCancelled: return "cancelled";
    case Status::kInternal: return "internal";
  }
  return "internal";
}

}  // namespace hex
