#include "synth/default_models.h"

#include <memory>

#include "body/paths.h"

namespace embody {

std::filesystem::path defaultDatabasePath() { return cacheDir() / "models" / "default.embodydb"; }
std::filesystem::path defaultModelPath() { return cacheDir() / "models" / "default.embodymd"; }
std::filesystem::path defaultSeedModelPath() { return cacheDir() / "models" / "seed.embodymd"; }

const BilinearModel* loadedDefaultModel() {
  static const std::unique_ptr<const BilinearModel> model =
      std::filesystem::exists(defaultModelPath())
          ? std::make_unique<const BilinearModel>(BilinearModel::load(defaultModelPath()))
          : nullptr;
  return model.get();
}

}  // namespace embody
