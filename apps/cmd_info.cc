// `embody info`: where the cache is, and what the MakeHuman package offers.
#include <algorithm>
#include <array>
#include <cstdio>

#include "apps/commands.h"
#include "body/body.h"
#include "body/paths.h"

namespace embody::apps {

Command addInfoCommand(CLI::App& app) {
  auto* sub =
      app.add_subcommand("info", "Print the cache location and the MakeHuman assets on offer");
  auto lists = std::make_shared<std::array<bool, 4>>();
  sub->add_flag("--poses", (*lists)[0], "List the pose names");
  sub->add_flag("--clothes", (*lists)[1], "List the clothes proxies");
  sub->add_flag("--modifiers", (*lists)[2], "List the regional shape modifiers");
  sub->add_flag("--skins", (*lists)[3], "List the skin textures");
  Command command;
  command.app = sub;
  command.run = [lists] {
    std::printf("embody %s\ncache: %s (EMBODY_CACHE overrides)\nmakehuman: %s\n", EMBODY_VERSION,
                cacheDir().c_str(), makehumanDir().c_str());
    if (!std::any_of(lists->begin(), lists->end(), [](bool b) { return b; })) return 0;
    const MakehumanData data = MakehumanData::load(makehumanDir());
    if ((*lists)[0]) {
      for (const auto& [name, pose] : data.poses) std::printf("pose %s\n", name.c_str());
    }
    if ((*lists)[1]) {
      for (const auto& name : data.clothes_names) std::printf("clothes %s\n", name.c_str());
    }
    if ((*lists)[2]) {
      for (const auto& name : regionalModifierNames(data))
        std::printf("modifier %s\n", name.c_str());
    }
    if ((*lists)[3]) {
      for (const auto& name : data.skin_names) std::printf("skin %s\n", name.c_str());
    }
    return 0;
  };
  return command;
}

}  // namespace embody::apps
