#include "synth/default_models.h"

#include "body/paths.h"

namespace embody {

std::filesystem::path defaultDatabasePath() { return cacheDir() / "models" / "default.embodydb"; }
std::filesystem::path defaultModelPath() { return cacheDir() / "models" / "default.embodymd"; }
std::filesystem::path defaultSeedModelPath() { return cacheDir() / "models" / "seed.embodymd"; }

}  // namespace embody
