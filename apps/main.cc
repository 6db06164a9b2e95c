// embody: the command line. Each subcommand lives in its own file (apps/cmd_*.cc) and
// registers itself here.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "apps/commands.h"
#include "core/error.h"

int main(int argc, char** argv) {
  CLI::App app{"embody: 3D pose and body shape of a person from a camera stream"};
  app.set_version_flag("--version", std::string("embody ") + EMBODY_VERSION);
  app.require_subcommand(1);
  embody::apps::registerCommands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    return embody::apps::runSelected(app);
  } catch (const embody::Error& e) {
    std::fprintf(stderr, "embody: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "embody: internal error: %s\n", e.what());
    return 2;
  }
}
