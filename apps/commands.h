#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <vector>

namespace embody {
struct ImageFitOptions;
}

namespace embody::apps {

// A subcommand: its CLI11 node and what runs when it is chosen (returns the exit code).
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

void registerCommands(CLI::App& app);

// The image fit's tuning options (iterations, constraint and prior weights, the focal
// prior), the same for `embody fit` and `embody eval fit` (cmd_fit.cc).
void addImageFitOptions(CLI::App* sub, ImageFitOptions& options);
int runSelected(CLI::App& app);

}  // namespace embody::apps
