// The set-up's default database and models (scripts/setup.sh), in <cache>/models:
// default.embodydb, default.embodymd (the default variant) and seed.embodymd (the seed's
// formulation, trained on the same subjects). The cache is body/paths.h's cacheDir().
#pragma once

#include <filesystem>

#include "model/bilinear_model.h"

namespace embody {

std::filesystem::path defaultDatabasePath();
std::filesystem::path defaultModelPath();
std::filesystem::path defaultSeedModelPath();

// The default model, loaded from defaultModelPath() once per process (thread-safe); null
// when the set-up has not made it. For tests and benchmarks that use it when present.
const BilinearModel* loadedDefaultModel();

}  // namespace embody
