// The set-up's default database and models (scripts/setup.sh), in <cache>/models:
// default.embodydb, default.embodymd (the default variant) and seed.embodymd (the seed's
// formulation, trained on the same subjects). The cache is body/paths.h's cacheDir().
#pragma once

#include <filesystem>

namespace embody {

std::filesystem::path defaultDatabasePath();
std::filesystem::path defaultModelPath();
std::filesystem::path defaultSeedModelPath();

}  // namespace embody
