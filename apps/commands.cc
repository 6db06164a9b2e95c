#include "apps/commands.h"

namespace embody::apps {

// Each cmd_*.cc defines one of these.
Command addDatabaseCommand(CLI::App& app);
Command addRenderCommand(CLI::App& app);
Command addInfoCommand(CLI::App& app);
Command addReplayCommand(CLI::App& app);
Command addTrainCommand(CLI::App& app);
Command addEvalCommand(CLI::App& app);
Command addFitCommand(CLI::App& app);
Command addDevicesCommand(CLI::App& app);

namespace {
std::vector<Command>& commands() {
  static std::vector<Command> all;
  return all;
}
}  // namespace

void registerCommands(CLI::App& app) {
  commands().push_back(addDatabaseCommand(app));
  commands().push_back(addRenderCommand(app));
  commands().push_back(addReplayCommand(app));
  commands().push_back(addTrainCommand(app));
  commands().push_back(addEvalCommand(app));
  commands().push_back(addFitCommand(app));
  commands().push_back(addInfoCommand(app));
  commands().push_back(addDevicesCommand(app));
}

int runSelected(CLI::App& app) {
  (void)app;
  for (const Command& command : commands()) {
    if (command.app->parsed()) return command.run();
  }
  return 1;
}

}  // namespace embody::apps
