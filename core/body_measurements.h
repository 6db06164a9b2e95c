// What embody measures of a body: stature, volume, weight and the three girths of the
// ANSUR II survey. Units: metres, m^3, kg. Body axes as in core/mesh.h.
#pragma once

namespace embody {

// Mean density of a whole living adult *including the air in the lungs*, because the
// volume measured is the one inside the skin surface. Tissue alone is ~1040-1060 kg/m^3
// (Siri's two-compartment rule D = 495 / (%fat + 450): 1053 at 20 % fat, 1042 at 25 %,
// 1031 at 30 %). Air at mid-breath (functional residual capacity ~2.5-3 L, plus ~0.1 L of
// gut gas) is ~4 % of a 70 L body, which brings the whole body to ~985-1010 kg/m^3 (people
// float after breathing in and sink after breathing out). 1000 kg/m^3 is the value for an
// average adult (~25 % fat) at rest breathing, and the centre of that range; it also gives
// the well-known rule that a body's volume in litres equals its mass in kg.
inline constexpr double kBodyDensityKgPerM3 = 1000.0;

struct BodyMeasurements {
  double height_m = 0;       // stature: crown to sole
  double volume_m3 = 0;      // inside the (capped) skin surface
  double weight_kg = 0;      // kBodyDensityKgPerM3 x volume
  double chest_girth_m = 0;  // ANSUR chestcircumference, at the nipples
  double waist_girth_m = 0;  // ANSUR waistcircumference, at the navel
  double hip_girth_m = 0;    // ANSUR buttockcircumference, at the buttocks' protrusion
  // The heights (y, body frame) of the horizontal planes the girths were taken in.
  double chest_level_y_m = 0;
  double waist_level_y_m = 0;
  double hip_level_y_m = 0;
};

}  // namespace embody
