// Shape parameters <-> JSON, as recordings and databases store them (measurements:
// model/biometrics.h):
// {"macro": {"gender": .., "age": .., ...}, "modifiers": {"group/target-min|max": v}}.
#pragma once

#include <nlohmann/json.hpp>

#include "body/body.h"
#include "body/measure.h"

namespace embody {

nlohmann::json shapeToJson(const ShapeParameters& shape);
// Throws embody::Error naming `what` and the field on a missing or mistyped field.
ShapeParameters shapeFromJson(const nlohmann::json& j, const std::string& what);

}  // namespace embody
