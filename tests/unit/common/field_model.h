// Test helper: a surface with its features, BVH and refinement field, built as the pipeline
// builds them (field and grid tests).
#pragma once

#include <gtest/gtest.h>

#include <utility>

#include "core/features/features.h"
#include "core/field/field.h"
#include "core/geometry/bvh.h"
#include "core/types.h"

namespace hex::testing {

struct FieldModel {
  Surface s;
  features::Features f;
  geometry::Bvh bvh;
  field::RefinementField field;
};

/** Features (default options), BVH and field (options `o`) of `s`; the field must build. */
inline FieldModel MakeFieldModel(Surface s, const field::FieldOptions& o = {}) {
  FieldModel m;
  m.s = std::move(s);
  m.f = features::IdentifyFeatures(m.s, {});
  m.bvh = geometry::Bvh(m.s);
  field::FieldResult r = field::BuildRefinementField(m.s, m.f, m.bvh, o);
  EXPECT_EQ(r.status, Status::kOk) << r.message;
  m.field = std::move(r.field);
  return m;
}

}  // namespace hex::testing
