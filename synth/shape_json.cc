#include "synth/shape_json.h"

#include "core/error.h"

namespace embody {
namespace {

struct MacroField {
  const char* name;
  double MacroParameters::*member;
};
constexpr MacroField kMacroFields[] = {{"gender", &MacroParameters::gender},
                                       {"age", &MacroParameters::age},
                                       {"muscle", &MacroParameters::muscle},
                                       {"weight", &MacroParameters::weight},
                                       {"height", &MacroParameters::height},
                                       {"proportions", &MacroParameters::proportions},
                                       {"african", &MacroParameters::african},
                                       {"asian", &MacroParameters::asian},
                                       {"caucasian", &MacroParameters::caucasian},
                                       {"breast_size", &MacroParameters::breast_size},
                                       {"breast_firmness", &MacroParameters::breast_firmness}};

}  // namespace

nlohmann::json shapeToJson(const ShapeParameters& shape) {
  nlohmann::json macro;
  for (const MacroField& f : kMacroFields) macro[f.name] = shape.macro.*f.member;
  return {{"macro", macro}, {"modifiers", shape.modifiers}};
}

ShapeParameters shapeFromJson(const nlohmann::json& j, const std::string& what) {
  ShapeParameters shape;
  if (!j.is_object() || !j.contains("macro") || !j["macro"].is_object()) {
    throw Error(what + ": shape parameters lack the 'macro' object");
  }
  for (const MacroField& f : kMacroFields) {
    if (!j["macro"].contains(f.name)) continue;  // MakeHuman's default
    if (!j["macro"][f.name].is_number()) {
      throw Error(what + ": macro field '" + f.name + "' is not a number");
    }
    shape.macro.*f.member = j["macro"][f.name].get<double>();
  }
  if (j.contains("modifiers")) {
    try {
      shape.modifiers = j["modifiers"].get<std::map<std::string, double>>();
    } catch (const nlohmann::json::exception&) {
      throw Error(what + ": 'modifiers' must map names to numbers");
    }
  }
  shape.macro.Check();
  return shape;
}

}  // namespace embody
