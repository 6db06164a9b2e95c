#include "synth/shape_json.h"

#include "model/error.h"

namespace embody {
namespace {

struct MacroField {
  const char* name;
  double MacroParameters::*member;
};
constexpr MacroField kMacroFields[] = {
    {"gender", &MacroParameters::gender},       {"age", &MacroParameters::age},
    {"muscle", &MacroParameters::muscle},       {"weight", &MacroParameters::weight},
    {"height", &MacroParameters::height},       {"proportions", &MacroParameters::proportions},
    {"african", &MacroParameters::african},     {"asian", &MacroParameters::asian},
    {"caucasian", &MacroParameters::caucasian}, {"breast_size", &MacroParameters::breast_size},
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

nlohmann::json measurementsToJson(const BodyMeasurements& m) {
  return {{"height_m", m.height_m},           {"weight_kg", m.weight_kg},
          {"volume_m3", m.volume_m3},         {"chest_girth_m", m.chest_girth_m},
          {"waist_girth_m", m.waist_girth_m}, {"hip_girth_m", m.hip_girth_m}};
}

BodyMeasurements measurementsFromJson(const nlohmann::json& j, const std::string& what) {
  BodyMeasurements m;
  const auto field = [&](const char* name, double& out) {
    if (!j.is_object() || !j.contains(name) || !j[name].is_number()) {
      throw Error(what + ": measurements lack a number '" + name + "'");
    }
    out = j[name].get<double>();
  };
  field("height_m", m.height_m);
  field("weight_kg", m.weight_kg);
  field("volume_m3", m.volume_m3);
  field("chest_girth_m", m.chest_girth_m);
  field("waist_girth_m", m.waist_girth_m);
  field("hip_girth_m", m.hip_girth_m);
  return m;
}

}  // namespace embody
